"""The states and kinds of a job, and the order in which kinds reach the worker pool."""

from __future__ import annotations

import enum


class JobStatus(enum.StrEnum):
    """A job's life: queued → running → done | failed | cancelled (running → queued again after a restart)."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class JobKind(enum.StrEnum):
    DIAGNOSIS = "diagnosis"
    TEMPLATE = "template"
    SIMULATION = "simulation"
    #: a stored diagnosis run again under the current model (planetscope reanalyze): after every other kind
    REANALYSIS = "reanalysis"


ACTIVE = (JobStatus.QUEUED, JobStatus.RUNNING)
TERMINAL = (JobStatus.DONE, JobStatus.FAILED, JobStatus.CANCELLED)

#: Work reaches the pool lowest number first: diagnoses and spectra, then reference simulations, then
#: template simulations, so that a cold bank being built never holds up the warm diagnoses behind it.
PRIORITY = {JobKind.DIAGNOSIS: 0, "spectrum": 0, JobKind.SIMULATION: 1, JobKind.TEMPLATE: 2, JobKind.REANALYSIS: 3}

#: A job whose run kills a worker process this many times fails instead of being queued again.
MAX_ATTEMPTS = 3
#: A job claimed this many times (each restart after a crash claims it again) fails instead.
MAX_INTERRUPTIONS = 6
