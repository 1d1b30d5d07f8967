"""Time-parallel segments of a record (docs/model.md §10.5): the plan, the shared arrays, the forked children.

The system is damped and forced, so it forgets its initial state: a record can be cut into segments of equal
work, the first integrated after the settling time as the serial run is, each later one in a forked child from
the static state :data:`SEGMENT_RUN_IN_S` before its first row. The integration of a segment is the caller's
(:func:`model.physics.simulation.simulate`); this module plans the segments (:func:`plan_segments`), gives the
arrays that a child writes and the parent reads (:func:`shared_empty`), and runs them (:func:`run_segments`):
the first here, the others in children, and here again any whose child failed or could not start.
"""

from __future__ import annotations

import itertools
import mmap
import os
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: Run-in of each time-parallel segment after the first [s] (``simulate(processes=...)``): simulated from the
#: static state and discarded like the settling time, long enough that the segment has forgotten where it
#: started. The transient from the static state decays to 1.5e-4 (relative L2 of a 30 s record spliced at
#: 15 s) after 1 s and to 4e-7 after 2 s (12 rpm, 40 % loose; healthy 4.9e-7, 90 % 6.9e-7), so 2 s puts the
#: splice 600 times below the integration error (3.2e-4, V8).
SEGMENT_RUN_IN_S = 2.0


@dataclass(frozen=True)
class Segment:
    """Record rows [first, last) of a time-parallel segment, after ``run_in`` samples from the static state."""

    first: int
    last: int
    run_in: int


#: How a segment is integrated: ``work(segment, report)``, ``report`` called with the samples done so far (or None).
Work = Callable[[Segment, Callable[[float], None] | None], None]


def usable_processes(processes: int) -> int:
    """``processes``, capped at the cores this process may run on; 1 where there is no fork."""
    if processes <= 1 or not hasattr(os, "fork"):
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(int(processes), cores))


def plan_segments(n_settle: int, n_record: int, n_run_in: int, stride: int, processes: int) -> list[Segment]:
    """The record split into ``processes`` segments of equal work (run-in plus rows), at multiples of ``stride``.

    The first segment starts after the settling time, the others after their run-in; fewer segments when
    a segment would record fewer rows than its run-in (the split would not pay).
    """
    for count in range(processes, 1, -1):
        share = (n_settle + (count - 1) * n_run_in + n_record) / count  # samples integrated per segment
        rows = [share - n_settle] + [share - n_run_in] * (count - 1)
        bounds = [0] + [int(round(sum(rows[:k]) / stride)) * stride for k in range(1, count)] + [n_record]
        spans = list(itertools.pairwise(bounds))
        if spans[0][1] > 0 and all(last - first >= n_run_in for first, last in spans[1:]):
            return [Segment(first, last, n_settle if k == 0 else n_run_in) for k, (first, last) in enumerate(spans)]
    return [Segment(0, n_record, n_settle)]


def shared_empty(shape: tuple) -> np.ndarray:
    """An uninitialised float64 array in anonymous shared memory: what a forked child writes, the parent reads."""
    count = int(np.prod(shape))
    return np.frombuffer(mmap.mmap(-1, max(8, 8 * count)), dtype=np.float64, count=count).reshape(shape)


def run_segments(work: Work, segments: Sequence[Segment], report: Callable[[float], None] | None) -> None:
    """Integrate every segment: ``work(first, report)`` here while each later one runs in a forked child, then
    here each whose child failed or could not start. Should the first fail, the children are killed."""
    first, *others = segments
    children = [_fork(work, segment) for segment in others]
    try:
        work(first, report)
    except BaseException:
        for pid in children:
            if pid > 0:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
        raise
    for segment, pid in zip(others, children, strict=True):
        if not _joined(pid):
            work(segment, None)  # the child failed (or could not start): this process does its part


def _fork(work: Work, segment: Segment) -> int:
    """Run ``work(segment, None)`` in a forked child; its pid, or −1 when no child could start."""
    try:
        pid = os.fork()
    except OSError:
        return -1
    if pid == 0:  # the child: its arrays are shared, its exit code says whether it finished
        code = 1
        try:
            work(segment, None)
            code = 0
        finally:
            os._exit(code)
    return pid


def _joined(pid: int) -> bool:
    """Wait for a child of :func:`_fork`; whether it did its segment."""
    if pid < 0:
        return False
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status) == 0
