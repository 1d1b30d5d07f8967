"""What every layer of the service shares: settings (:mod:`~app.core.settings`), JSON logs
(:mod:`~app.core.logs`), the one time rule (:mod:`~app.core.times`), JSON values (:mod:`~app.core.jsonutil`),
Prometheus metrics (:mod:`~app.core.metrics`), RFC 9457 problem documents (:mod:`~app.core.problems`) and the
data disk's free-space floor (:mod:`~app.core.diskspace`).

May import :mod:`model` and third-party libraries only, nothing else of :mod:`app`.
"""
