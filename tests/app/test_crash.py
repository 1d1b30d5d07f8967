"""The crash proof: SIGKILL a real ``planetscope serve`` (and its worker processes) in the middle of a burst.

A server on a warm data directory (2 workers, a synchronous budget of 0.5 s,
so some posts answer 201 and some 202) takes a burst of distinct f32le posts
from several concurrent clients; once some have been answered, its whole
process group is killed with SIGKILL. A new server on the same data
directory must then show that docs/api.md's promises held:

- every post answered 2xx is there (same asset, measured_at and record
  sha256), done or with its job queued/running, and every one reaches done
  (the jobs that were running at the kill are run again);
- no content is stored twice (the asset's list, counted by sha256);
- a post that got no answer, posted again, is answered once: 200 with the
  stored diagnosis if it had been stored before the kill (its answer was
  lost), else 201/202; a second repeat is a 200 with the same id;
- after a graceful stop, ``PRAGMA integrity_check`` is "ok", no foreign key
  is dangling, and every stored record file hashes to its name.

The machinery (:class:`Server`, :func:`burst_and_kill`, the checks) is shared
with ``benchmarks/crash.py``, which repeats the kill and restart for several
rounds. Bounded: one burst of :data:`POSTS` posts, loopback only.
"""

from __future__ import annotations

import shutil

import pytest

from tests.support.crash import crash_round, describe
from tests.support.process import Server

#: the test's burst: posts, concurrent clients, answers seen before the kill
POSTS = 36
CLIENTS = 6
KILL_AFTER = 14


# ---------------------------------------------------------------- the test
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_sigkill_mid_burst_loses_no_answered_post(tmp_path, warm_data_dir, record_bytes):
    data_dir = tmp_path / "data"
    shutil.copytree(warm_data_dir / "templates", data_dir / "templates")
    servers: list[Server] = []
    try:
        result = crash_round(
            data_dir,
            record_bytes["samples_loose"],
            tmp_path,
            posts=POSTS,
            clients=CLIENTS,
            kill_after=KILL_AFTER,
            asset_id="WTG-CRASH",
            servers=servers,
        )
    finally:
        for server in servers:
            server.close()
    report = describe(result)
    print(report)
    burst = result.burst
    assert burst.answered, f"no post was answered before the kill:\n{report}"
    assert burst.lost or burst.unsent, f"the kill came after the whole burst was answered:\n{report}"
    # the kill interrupted running work: some job was claimed by the dead server and ran again
    assert max(result.attempts.values(), default=0) >= 2, f"no job was run again after the kill:\n{report}"
    assert result.ok, report
