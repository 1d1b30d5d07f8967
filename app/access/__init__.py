"""Who may do what: the API keys file (:mod:`~app.access.keys`: SHA-256 digests, scopes, assets) and the
authentication of a request against it, with the per-key rate limit (:mod:`~app.access.auth`).

May import :mod:`app.persistence` and :mod:`app.core`, never :mod:`app.jobs`, :mod:`app.web` or the CLI.
"""
