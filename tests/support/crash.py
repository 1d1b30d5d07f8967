"""The crash proof's parts: a real ``planetscope serve`` in its own process group, bursts of posts, SIGKILL,
restart, and the checks that nothing answered is lost (tests/app/test_crash.py and benchmarks/crash.py)."""

from __future__ import annotations

import collections
import datetime as dt
import hashlib
import json
import sqlite3
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from tests.support.process import Server, node_env

FS_HZ = 5120
SPEED_RPM = 12
DONE_TIMEOUT_S = 120.0
BASE_TIME = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)


# ---------------------------------------------------------------- the server process
def server_env(
    data_dir: Path, *, workers: int = 2, sync_budget_s: float = 0.5, log_level: str = "INFO"
) -> dict[str, str]:
    """The environment of a keyless (loopback) server on ``data_dir``."""
    return node_env(data_dir, workers=workers, sync_budget_s=sync_budget_s, log_level=log_level)


# ---------------------------------------------------------------- the posts
@dataclass
class Post:
    index: int
    asset_id: str
    measured_at: str
    data: bytes
    sha256: str
    idempotency_key: str | None = None  # half the posts repeat by key, the others by content alone
    sent: bool = False
    status: int | None = None  # the HTTP status of the answer, None: no answer
    diagnosis_id: str | None = None
    job_id: str | None = None
    error: str | None = None  # the transport error of a post that got no answer
    body: dict = field(default_factory=dict)

    @property
    def answered(self) -> bool:
        return self.status is not None and 200 <= self.status < 300


def make_posts(samples: np.ndarray, count: int, *, asset_id: str, start: int = 0) -> list[Post]:
    """``count`` posts of distinct content (a tiny offset each) and distinct measured_at (a minute apart); the
    odd ones carry an Idempotency-Key."""
    posts = []
    for i in range(start, start + count):
        data = (samples + 1e-7 * (i + 1)).astype("<f4").tobytes()
        at = (BASE_TIME + dt.timedelta(minutes=i)).isoformat().replace("+00:00", "Z")
        key = f"{asset_id}-{i}" if i % 2 else None
        posts.append(Post(i, asset_id, at, data, hashlib.sha256(data).hexdigest(), key))
    assert len({p.sha256 for p in posts}) == count, "the posts' contents are not distinct"
    return posts


def call(client: httpx.Client, method: str, url: str, *, tries: int = 30, **kwargs: Any) -> httpx.Response:
    """A request, repeated after ``Retry-After`` while the keyless caller's rate answers 429 (checked before the
    body is read, so a 429 left nothing behind)."""
    kwargs.setdefault("timeout", 60)
    for _ in range(tries - 1):
        answer = client.request(method, url, **kwargs)
        if answer.status_code != 429:
            return answer
        time.sleep(min(float(answer.headers.get("retry-after", "1")), 5.0))
    return client.request(method, url, **kwargs)


def send(client: httpx.Client, base_url: str, post: Post) -> httpx.Response:
    metadata = {
        "asset_id": post.asset_id,
        "measured_at": post.measured_at,
        "fs_hz": FS_HZ,
        "speed_rpm": SPEED_RPM,
        "power_kw": 2000.0,
    }
    headers = {"Idempotency-Key": post.idempotency_key} if post.idempotency_key else {}
    return call(
        client,
        "POST",
        f"{base_url}/v1/diagnoses",
        files={"record": (f"r{post.index}.f32le", post.data)},
        data={"metadata": json.dumps(metadata)},
        headers=headers,
    )


def _record_answer(post: Post, answer: httpx.Response) -> None:
    post.status = answer.status_code
    try:
        post.body = answer.json()
    except ValueError:
        post.body = {"text": answer.text[:500]}
    if answer.status_code in (200, 201):
        post.diagnosis_id, post.job_id = post.body.get("id"), post.body.get("job_id")
    elif answer.status_code == 202:
        post.diagnosis_id, post.job_id = post.body.get("diagnosis_id"), post.body.get("job_id")


@dataclass
class Burst:
    """What the burst saw, fixed when it ended (the posts themselves are updated by the reposts later)."""

    posts: list[Post]
    killed_after_s: float = 0.0
    answered_at_kill: int = 0
    survivors: list[int] = field(default_factory=list)  # group members still running after the SIGKILL
    children_before_kill: list[int] = field(default_factory=list)
    answered: list[Post] = field(default_factory=list)  # answered 2xx
    lost: list[Post] = field(default_factory=list)  # sent, but no answer came (in flight at the kill)
    unsent: list[Post] = field(default_factory=list)  # not sent before the kill
    statuses: dict[str, int] = field(default_factory=dict)

    def freeze(self) -> None:
        self.answered = [p for p in self.posts if p.answered]
        self.lost = [p for p in self.posts if p.sent and p.status is None]
        self.unsent = [p for p in self.posts if not p.sent]
        self.statuses = dict(
            sorted(collections.Counter(str(p.status) if p.sent else "unsent" for p in self.posts).items())
        )


def burst_and_kill(
    server: Server, posts: list[Post], *, clients: int, kill_after: int, timeout_s: float = 120.0
) -> Burst:
    """Post ``posts`` from ``clients`` threads; SIGKILL the server's group once ``kill_after`` are answered."""
    burst = Burst(posts)
    pending = collections.deque(posts)
    lock = threading.Lock()
    answered = threading.Condition(lock)
    stop = threading.Event()
    count = [0]

    def client_loop() -> None:
        with httpx.Client() as client:
            while not stop.is_set():
                with lock:
                    if not pending:
                        return
                    post = pending.popleft()
                    post.sent = True
                try:
                    answer = send(client, server.base_url, post)
                except httpx.ConnectError as exc:  # no connection: the server never saw this post
                    post.sent, post.error = False, f"{type(exc).__name__}: {exc}"
                    continue
                except httpx.TransportError as exc:  # sent, and the connection died before the answer
                    post.error = f"{type(exc).__name__}: {exc}"
                    continue
                with answered:
                    _record_answer(post, answer)
                    count[0] += 1
                    answered.notify_all()

    threads = [threading.Thread(target=client_loop, name=f"crash-client-{k}", daemon=True) for k in range(clients)]
    started = time.monotonic()
    for thread in threads:
        thread.start()
    deadline = time.monotonic() + timeout_s
    with answered:
        while count[0] < kill_after and any(t.is_alive() for t in threads) and time.monotonic() < deadline:
            answered.wait(0.1)
        burst.answered_at_kill = count[0]
    burst.children_before_kill = server.worker_pids()
    stop.set()  # no new posts; the ones in flight stay in flight
    burst.survivors = server.sigkill_group()
    burst.killed_after_s = time.monotonic() - started
    for thread in threads:
        thread.join(30)
    burst.freeze()
    return burst


def warm_workers(client: httpx.Client, server: Server, samples: np.ndarray, workers: int, start: int) -> list[Post]:
    """One post per worker at once (each worker parses the template bank on its first diagnosis)."""
    posts = make_posts(samples, workers, asset_id="WTG-WARM", start=start)

    def one(post: Post) -> None:
        post.sent = True
        with httpx.Client() as own:
            _record_answer(post, send(own, server.base_url, post))

    threads = [threading.Thread(target=one, args=(p,)) for p in posts]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(120)
    for post in posts:
        if not post.answered:
            raise AssertionError(f"warm-up post answered {post.status}: {post.body}\n{server.log()}")
    return posts


# ---------------------------------------------------------------- the checks after the restart
def list_asset(client: httpx.Client, base_url: str, asset_id: str, limit: int = 100) -> list[dict]:
    """Every diagnosis of ``asset_id``, following the cursor."""
    items: list[dict] = []
    cursor = None
    while True:
        params: dict[str, Any] = {"asset_id": asset_id, "limit": limit}
        if cursor:
            params["cursor"] = cursor
        answer = call(client, "GET", f"{base_url}/v1/diagnoses", params=params)
        answer.raise_for_status()
        page = answer.json()
        items.extend(page["items"])
        cursor = page["next_cursor"]
        if not cursor:
            return items


def _same_instant(a: str, b: str) -> bool:
    return dt.datetime.fromisoformat(a.replace("Z", "+00:00")) == dt.datetime.fromisoformat(b.replace("Z", "+00:00"))


def check_answered_present(client: httpx.Client, base_url: str, posts: Iterable[Post]) -> tuple[list[str], dict]:
    """Every answered post is stored as answered, done or with an active job; (failures, statuses at restart)."""
    failures: list[str] = []
    seen: collections.Counter = collections.Counter()
    for post in posts:
        answer = call(client, "GET", f"{base_url}/v1/diagnoses/{post.diagnosis_id}")
        if answer.status_code != 200:
            failures.append(
                f"post {post.index} answered {post.status} ({post.diagnosis_id}) is gone after the kill: "
                f"GET {answer.status_code}"
            )
            continue
        doc = answer.json()
        if (
            doc["asset_id"] != post.asset_id
            or not _same_instant(doc["measured_at"], post.measured_at)
            or doc["record"]["sha256"] != post.sha256
        ):
            failures.append(
                f"post {post.index}: stored {doc['asset_id']} {doc['measured_at']} "
                f"{doc['record']['sha256'][:12]} differs from the post"
            )
        if post.status == 201 and doc["status"] != "done":
            failures.append(f"post {post.index} answered 201 (done) is {doc['status']} after the restart")
        if doc["status"] == "done":
            seen["done"] += 1
        elif doc["status"] == "pending":
            job = call(client, "GET", f"{base_url}/v1/jobs/{doc['job_id']}").json()
            seen[f"pending/{job.get('status')}"] += 1
            if job.get("status") not in ("queued", "running", "done"):
                failures.append(f"post {post.index}: pending diagnosis with job {job.get('status')}: {job}")
        else:
            failures.append(f"post {post.index}: diagnosis {doc['status']} after the restart: {doc.get('error')}")
    return failures, dict(seen)


def wait_all_done(
    client: httpx.Client, base_url: str, diagnosis_ids: Iterable[str], timeout_s: float = DONE_TIMEOUT_S
) -> tuple[list[str], dict[str, int]]:
    """Poll until every diagnosis is done; (failures, the attempts of each one's job)."""
    waiting = set(diagnosis_ids)
    attempts: dict[str, int] = {}
    failures: list[str] = []
    deadline = time.monotonic() + timeout_s
    while waiting and time.monotonic() < deadline:
        for diagnosis_id in sorted(waiting):
            doc = call(client, "GET", f"{base_url}/v1/diagnoses/{diagnosis_id}").json()
            if doc.get("status") == "pending":
                continue
            waiting.discard(diagnosis_id)
            job = call(client, "GET", f"{base_url}/v1/jobs/{doc['job_id']}").json()
            attempts[diagnosis_id] = job.get("attempts", 0)
            if doc.get("status") != "done" or job.get("status") != "done":
                failures.append(
                    f"{diagnosis_id} ended {doc.get('status')} (job {job.get('status')}): "
                    f"{doc.get('error') or job.get('error')}"
                )
        if waiting:
            time.sleep(0.5)
    failures.extend(f"{d} still pending after {timeout_s:.0f} s" for d in sorted(waiting))
    return failures, attempts


def check_unique(items: list[dict], posts: Iterable[Post]) -> list[str]:
    """No content twice in the asset's list; each answered post's sha256 is there once, with its id."""
    failures = []
    by_sha = collections.Counter(item["record"]["sha256"] for item in items)
    failures += [f"sha256 {sha[:12]} stored {n} times" for sha, n in by_sha.items() if n > 1]
    ids = {item["record"]["sha256"]: item["id"] for item in items}
    for post in posts:
        if post.answered and ids.get(post.sha256) != post.diagnosis_id:
            failures.append(f"post {post.index}: answered id {post.diagnosis_id}, listed {ids.get(post.sha256)}")
    return failures


@dataclass
class Repost:
    failures: list[str]
    stored_before: int  # no-answer posts that turned out stored (their answer was lost)
    new: int  # no-answer posts that were not stored, now accepted
    statuses: dict[str, int]


def repost_unanswered(client: httpx.Client, base_url: str, posts: list[Post], items: list[dict]) -> Repost:
    """Post every unanswered post again, twice: 200 with the stored id if it was stored, else 201/202; then 200."""
    failures: list[str] = []
    stored = {item["record"]["sha256"]: item["id"] for item in items}
    statuses: collections.Counter = collections.Counter()
    stored_before = new = 0
    for post in posts:
        if post.answered:
            continue
        if not post.sent and post.sha256 in stored:
            failures.append(f"post {post.index} was never sent but is stored")
        answer = send(client, base_url, post)
        statuses[str(answer.status_code)] += 1
        previous = stored.get(post.sha256)
        _record_answer(post, answer)
        if previous is not None:
            stored_before += 1
            if answer.status_code != 200 or post.diagnosis_id != previous:
                failures.append(
                    f"post {post.index} (stored before the kill as {previous}) reposted: "
                    f"{answer.status_code} {post.diagnosis_id}, expected 200 {previous}"
                )
        else:
            new += 1
            if answer.status_code not in (201, 202):
                failures.append(f"post {post.index} (not stored) reposted: {answer.status_code} {answer.text[:300]}")
        if post.answered:
            repeat = send(client, base_url, post)
            rid = repeat.json().get("id") if repeat.status_code == 200 else None
            if repeat.status_code != 200 or rid != post.diagnosis_id:
                failures.append(
                    f"post {post.index} repeated: {repeat.status_code} {rid}, expected 200 {post.diagnosis_id}"
                )
    return Repost(failures, stored_before, new, dict(sorted(statuses.items())))


@dataclass
class Integrity:
    integrity_check: str
    foreign_key_violations: int
    records: int  # rows of the records table
    files: int  # record files in the store
    bad_files: list[str]  # files whose content does not hash to their name, or rows without a file
    temp_files: list[str]  # leftovers of a write cut by the kill (.tmp-*)
    unreferenced_files: int  # files no row names (written before the kill, row never committed)
    active_jobs: int  # jobs still queued or running after the graceful stop

    @property
    def ok(self) -> bool:
        return self.integrity_check == "ok" and not self.foreign_key_violations and not self.bad_files


def check_integrity(data_dir: Path) -> Integrity:
    """Open the stopped server's SQLite file and its record store: is everything whole and consistent?"""
    connection = sqlite3.connect(data_dir / "planetscope.db")
    try:
        check = "; ".join(row[0] for row in connection.execute("PRAGMA integrity_check").fetchall())
        fk = len(connection.execute("PRAGMA foreign_key_check").fetchall())
        rows = {sha for (sha,) in connection.execute("SELECT sha256 FROM records")}
        active = connection.execute("SELECT count(*) FROM jobs WHERE status IN ('queued', 'running')").fetchone()[0]
    finally:
        connection.close()
    root = data_dir / "records"
    bad, temp, files = [], [], set()
    for path in sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else []:
        if path.name.startswith(".tmp-"):
            temp.append(str(path.relative_to(data_dir)))
            continue
        if path.name == ".ready-probe":
            continue
        files.add(path.name)
        if hashlib.sha256(path.read_bytes()).hexdigest() != path.name or path.parent.name != path.name[:2]:
            bad.append(f"{path.relative_to(data_dir)} does not hash to its name")
    bad += [f"records row {sha[:12]} has no file" for sha in sorted(rows - files)]
    return Integrity(check, fk, len(rows), len(files), bad, temp, len(files - rows), active)


# ---------------------------------------------------------------- one round, as the test and the benchmark run it
@dataclass
class Round:
    burst: Burst
    ready_after_restart_s: float = 0.0
    at_restart: dict = field(default_factory=dict)
    attempts: dict = field(default_factory=dict)
    repost: Repost | None = None
    listed: int = 0
    stop_code: int | None = None
    integrity: Integrity | None = None
    failures: dict[str, list[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not any(self.failures.values())


def crash_round(
    data_dir: Path,
    samples: np.ndarray,
    log_dir: Path,
    *,
    posts: int,
    clients: int,
    kill_after: int,
    asset_id: str,
    start: int = 0,
    sync_budget_s: float = 0.5,
    workers: int = 2,
    servers: list | None = None,
) -> Round:
    """Start, burst, SIGKILL, restart, check, stop gracefully, check the files: one round."""
    env = server_env(data_dir, workers=workers, sync_budget_s=sync_budget_s)
    started = servers if servers is not None else []
    batch = make_posts(samples, posts, asset_id=asset_id, start=start)
    with httpx.Client() as client:
        first = Server(env, log_dir / f"serve-{asset_id}-1.log")
        started.append(first)
        first.wait_ready(client)
        warm_workers(client, first, samples, workers, start=50_000 + start)
        burst = burst_and_kill(first, batch, clients=clients, kill_after=kill_after)
        result = Round(burst)
        result.failures["kill"] = [f"group members alive after SIGKILL: {burst.survivors}"] if burst.survivors else []
        result.failures["kill"] += (
            []
            if len(burst.children_before_kill) >= workers
            else [f"only {burst.children_before_kill} child processes before the kill"]
        )
        result.failures["kill"] += [
            f"post {p.index}: {p.status} {p.body}" for p in batch if p.status is not None and not p.answered
        ]

        second = Server(env, log_dir / f"serve-{asset_id}-2.log")
        started.append(second)
        result.ready_after_restart_s = second.wait_ready(client)
        base = second.base_url
        answered = burst.answered
        result.failures["present"], result.at_restart = check_answered_present(client, base, answered)
        failures, result.attempts = wait_all_done(client, base, [p.diagnosis_id for p in answered])
        result.failures["done"] = failures
        items = list_asset(client, base, asset_id)
        result.failures["unique"] = check_unique(items, batch)
        result.repost = repost_unanswered(client, base, batch, items)
        result.failures["repost"] = result.repost.failures
        failures, more = wait_all_done(
            client, base, [p.diagnosis_id for p in batch if p.answered and p.diagnosis_id not in result.attempts]
        )
        result.attempts.update(more)
        items = list_asset(client, base, asset_id)
        result.listed = len(items)
        result.failures["final"] = failures + check_unique(items, batch)
        if len(items) != posts or {i["record"]["sha256"] for i in items} != {p.sha256 for p in batch}:
            result.failures["final"].append(f"{len(items)} diagnoses listed for {posts} distinct posts")
        result.stop_code = second.terminate()
        if result.stop_code != 0:
            result.failures["final"].append(f"the restarted server exited {result.stop_code} on SIGTERM")
    result.integrity = check_integrity(data_dir)
    integrity = result.integrity
    result.failures["integrity"] = (
        [] if integrity.integrity_check == "ok" else [f"PRAGMA integrity_check: {integrity.integrity_check}"]
    )
    if integrity.foreign_key_violations:
        result.failures["integrity"].append(f"{integrity.foreign_key_violations} foreign key violations")
    if integrity.active_jobs:
        result.failures["integrity"].append(f"{integrity.active_jobs} jobs still queued/running after the stop")
    result.failures["integrity"] += integrity.bad_files
    return result


def describe(result: Round) -> str:
    b = result.burst
    lines = [
        f"burst: {len(b.posts)} posts, {len(b.posts) - len(b.unsent)} sent, answers {b.statuses}, "
        f"SIGKILL after {b.killed_after_s:.1f} s with {b.answered_at_kill} answered "
        f"({len(b.children_before_kill)} child processes killed with the server)",
        f"restart: ready in {result.ready_after_restart_s:.1f} s; answered ones at restart: {result.at_restart};"
        f" job attempts {dict(sorted(collections.Counter(result.attempts.values()).items()))}",
    ]
    if result.repost is not None:
        lines.append(
            f"repost of the {len(b.lost)} lost + {len(b.unsent)} unsent: {result.repost.statuses}, "
            f"{result.repost.stored_before} had been stored before the kill"
        )
    if result.integrity is not None:
        i = result.integrity
        lines.append(
            f"files: integrity_check {i.integrity_check}, {i.records} record rows, {i.files} files, "
            f"{len(i.temp_files)} temp leftovers, {i.unreferenced_files} unreferenced"
        )
    for name, failures in result.failures.items():
        lines += [f"FAIL {name}: {f}" for f in failures]
    return "\n".join(lines)
