"""The HTTP face: the FastAPI application (:mod:`~app.web.application`), its ``/v1`` routes
(:mod:`~app.web.routes`), request and response schemas (:mod:`~app.web.schemas`), middleware, the Host and
cross-site checks (:mod:`~app.web.origin`), uvicorn's HTTP protocol with a header deadline and a connection
limit (:mod:`~app.web.protocol`), the database off the event loop (:mod:`~app.web.database`), the routes'
dependencies (:mod:`~app.web.deps`: settings, the database, the stores, the runner, the caller's key), an
upload's checks and a correction's (:mod:`~app.web.ingest`, :mod:`~app.web.checks`,
:mod:`~app.web.corrections`), the repeat and refusal protocol of a post that creates a
diagnosis (:mod:`~app.web.answers`), documents and plots of what is stored (:mod:`~app.web.documents`,
:mod:`~app.web.plots`), the OpenAPI document (:mod:`~app.web.openapi`) and the console
(:mod:`~app.web.console`).

May import :mod:`app.jobs`, :mod:`app.access`, :mod:`app.persistence` and :mod:`app.core`, never the CLI.
"""
