"""The HTTP face: the FastAPI application (:mod:`~app.web.application`), its ``/v1`` routes
(:mod:`~app.web.routes`), request and response schemas (:mod:`~app.web.schemas`), middleware, the Host and
cross-site checks (:mod:`~app.web.origin`), dependencies (:mod:`~app.web.deps`), the repeat and refusal
protocol of a post (:mod:`~app.web.protocol`), uploads and corrections (:mod:`~app.web.ingest`,
:mod:`~app.web.corrections`), documents and plots of what is stored (:mod:`~app.web.documents`,
:mod:`~app.web.plots`), the OpenAPI document (:mod:`~app.web.openapi`) and the console
(:mod:`~app.web.console`).

May import :mod:`app.jobs`, :mod:`app.access`, :mod:`app.persistence` and :mod:`app.core`, never the CLI.
"""
