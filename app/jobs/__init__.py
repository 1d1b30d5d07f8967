"""Jobs: the work behind the API, run off the request path.

The job store (:mod:`~app.jobs.store`) claims, leases and completes job rows; the runner of each service
process (:mod:`~app.jobs.runner`) dispatches claimed jobs to a pool of worker processes
(:mod:`~app.jobs.pool`), locally or through the PostgreSQL queue (:mod:`~app.jobs.queue`,
:mod:`~app.jobs.worker`). The task functions the workers run are :mod:`~app.jobs.tasks`; the cost budget of a
simulation is :mod:`~app.jobs.cost`; fleet work (a power curve's banks, re-analyses) is :mod:`~app.jobs.fleet`
and baselines built from an asset's diagnoses are :mod:`~app.jobs.baselines`.

May import :mod:`app.persistence` and :mod:`app.core`, never :mod:`app.web`, :mod:`app.access` or the CLI.
"""

from app.jobs.runner import JobRunner
from app.jobs.store import JobStore, index_bank, reindex_cache

__all__ = ["JobRunner", "JobStore", "index_bank", "reindex_cache"]
