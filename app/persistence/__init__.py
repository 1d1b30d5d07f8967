"""What the service keeps: the tables (:mod:`~app.persistence.db`) and their migrations, the sessions that keep
the fleet table in step (:mod:`~app.persistence.sessions`, :mod:`~app.persistence.assets`), the queries the
routes and jobs share (:mod:`~app.persistence.repository`), job rows' vocabulary and helpers
(:mod:`~app.persistence.jobrows`), and the blob store of records, simulations and template banks
(:mod:`~app.persistence.blobs`).

May import :mod:`app.core` only, never :mod:`app.jobs`, :mod:`app.access`, :mod:`app.web` or the CLI.
"""
