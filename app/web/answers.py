"""The answer to a post that creates a diagnosis (an upload, a correction): the repeat and refusal protocol.

A post is keyed by its record (:func:`app.persistence.repository.dedup_key`: asset, measured_at, content) and,
when it carries one, by its ``Idempotency-Key``. The rules (docs/api.md, "Repeats"):

- **first post:** the diagnosis is created and its job waited on for the synchronous budget: 201 with the
  diagnosis when it ended, 202 with the job while it runs, the refusal's 422 when the analysis refused the
  record (and nothing is kept), 409 when it was cancelled meanwhile;
- **repeat:** the first post's answer, waited for as the first post waits (concurrent repeats of a pending
  post get what it gets, also its refusal, remembered for :data:`REFUSAL_MEMORY_S`);
- **the same Idempotency-Key** with another record is 409, with the same record and other metadata 422;
- **a repost with other metadata of a record the analysis refused after a 202** corrects that diagnosis (its
  bytes were not kept, so only a repost can bring them).

:class:`PostAnswers` holds the two memories a process shares between concurrent posts: which first posts are
still deciding their answer, and the refusals told to their repeats.
"""

from __future__ import annotations

import asyncio
import json
import time
from typing import Any

from fastapi import Response
from fastapi.responses import JSONResponse

from app.access.auth import Principal
from app.core.problems import Problem, field_problem
from app.persistence import repository as repo
from app.persistence.db import DiagnosisRow
from app.web import corrections
from app.web.database import Database
from app.web.documents import diagnosis_document
from app.web.ingest import CheckedRecord
from app.web.schemas import Accepted, Diagnosis

#: how long the refusal of a record is kept for the concurrent repeats of its post [s]
REFUSAL_MEMORY_S = 600.0


def diagnosis_answer(row: DiagnosisRow) -> Diagnosis:
    """The ``Diagnosis`` document of a stored row."""
    return Diagnosis.model_validate(diagnosis_document(row))


def accepted_answer(row: DiagnosisRow) -> JSONResponse:
    """202 with the job of a pending diagnosis."""
    accepted = Accepted(job_id=row.job_id, diagnosis_id=row.id, status_url=f"/v1/jobs/{row.job_id}")
    return JSONResponse(accepted.model_dump(exclude_none=True), 202, headers={"Location": f"/v1/diagnoses/{row.id}"})


def _key_conflict(detail: str) -> Problem:
    return Problem(409, detail, slug="conflict")


def repeat_of(session: Any, owner: str, idempotency_key: str | None, dedup: str) -> DiagnosisRow | None:
    """The diagnosis an earlier post made of this record (or under this Idempotency-Key), if any; 409 when the
    key was used for another record."""
    try:
        return repo.find_repeat(session, owner, idempotency_key, dedup)
    except repo.IdempotencyConflict:
        raise _key_conflict(
            "this Idempotency-Key was used for another record (asset, measured_at or content differ); "
            "use a new key for a new record"
        ) from None


def check_same_request(row: DiagnosisRow, owner: str, idempotency_key: str | None, stored_meta: dict[str, Any]) -> None:
    """A post under an Idempotency-Key that an earlier post used is a retry of it: the same record (checked by
    the dedup key) and the same metadata. Other metadata under the same key is the IETF Idempotency-Key
    draft's 422 (the key reused with another payload), never the first post's answer to other metadata."""
    if idempotency_key is None or row.idempotency_key != idempotency_key or row.idempotency_owner != owner:
        return
    first = row.request_metadata or {}
    fresh = json.loads(json.dumps(stored_meta))
    differ = sorted(k for k, v in fresh.items() if k != "filename" and first.get(k) != v)
    if differ:
        named = ", ".join(f"metadata.{k}" for k in differ[:6])
        raise Problem(
            422,
            f"this Idempotency-Key was used for the same record with other metadata ({named} differ): a retry "
            "must repeat its request exactly. Use a new Idempotency-Key for a new request",
            slug="idempotency-key-reused",
            errors=[{"loc": ["header", "Idempotency-Key"], "msg": f"first used with other {named}"}],
        )


def correcting_a_refusal(
    row: DiagnosisRow, owner: str, idempotency_key: str | None, stored_meta: dict[str, Any]
) -> list[str]:
    """The fields a repost changes of a diagnosis the analysis refused after its 202 (found by its record, not by
    this post's Idempotency-Key): such a record's bytes are not kept, so a correction of it can only come with
    them, as a repost; [] when the post is a plain repeat."""
    by_key = idempotency_key is not None and row.idempotency_key == idempotency_key and row.idempotency_owner == owner
    if by_key or not repo.refused(row.status, row.error):
        return []
    return corrections.changed_fields(row.request_metadata, stored_meta)


def _cancelled(error: dict[str, Any] | None) -> bool:
    return (error or {}).get("title") in ("cancelled", "templates cancelled")


def refusal_problem(error: dict[str, Any]) -> Problem:
    """The 422 of a record the analysis refused, naming the field as the upload's form has it."""
    field = error["field"]
    field = field if field.startswith(("record", "metadata")) else f"record.{field}"
    return field_problem(field, error["detail"], prefix=("body",), slug="invalid-record")


async def accept_correction(
    db: Database, records: Any, principal: Principal, row: DiagnosisRow, checked: CheckedRecord, fields: list[str]
) -> tuple[DiagnosisRow | None, bool]:
    """Commit the correction of diagnosis ``row`` with the checked record's metadata: (the new diagnosis, whether
    this call made it; None when ``row`` was discarded meanwhile). Refused as gone when the sweep took the
    record's bytes between their check and the commit."""
    exempt = principal.anonymous or principal.has_scope("admin")

    def accept(session: Any) -> tuple[DiagnosisRow | None, bool]:
        try:
            return repo.accept_correction(
                session,
                diagnosis_id=row.id,
                owner=principal.id,
                meta=checked.stored_meta,
                record_info=checked.record_info,
                corrected_fields=fields,
                records=records,
                quota_exempt=exempt,
            )
        except repo.RecordGone:
            raise corrections.gone_problem(row) from None

    return await db.write(accept)


class PostAnswers:
    """The answers of the posts that create diagnoses, in one service process (``app.state.answers``)."""

    def __init__(self) -> None:
        #: diagnosis id → an event set when its first post has decided its answer
        self.creating: dict[str, asyncio.Event] = {}
        #: dedup key → (when, error): refusals told to the concurrent repeats of a post
        self.refusals: dict[str, tuple[float, dict[str, Any]]] = {}

    # ---------------------------------------------------------------- an upload
    async def post(
        self,
        db: Database,
        records: Any,
        runner: Any,
        settings: Any,
        principal: Principal,
        response: Response,
        checked: CheckedRecord,
        data: bytes,
        idempotency_key: str | None,
    ) -> Any:
        """The answer to ``POST /v1/diagnoses`` of a checked record: stored and diagnosed once, however often and
        however concurrently it is posted."""
        meta = checked.stored_meta
        sha = checked.parsed.sha256  # read_record hashed the raw bytes
        asset_id, measured_at = checked.asset_id, checked.measured_at
        dedup = repo.dedup_key(asset_id, measured_at, sha)
        # a repeat, or a 409/422, is answered before anything is written
        row = await db.read(repeat_of, principal.id, idempotency_key, dedup)
        if row is not None:
            check_same_request(row, principal.id, idempotency_key, meta)
            fields = correcting_a_refusal(row, principal.id, idempotency_key, meta)
            if fields:
                return await self._correct_refusal(
                    db, records, runner, settings, principal, response, row, checked, fields, data
                )
        created = False
        if row is None:
            await asyncio.to_thread(records.put, data)
            exempt = principal.anonymous or principal.has_scope("admin")

            def accept(session: Any) -> tuple[DiagnosisRow, bool]:
                try:
                    return repo.accept_diagnosis(
                        session,
                        owner=principal.id,
                        idempotency_key=idempotency_key,
                        dedup=dedup,
                        sha=sha,
                        size=len(data),
                        meta=meta,
                        record_info=checked.record_info,
                        asset_id=asset_id,
                        measured_at=measured_at,
                        quota_exempt=exempt,
                    )
                except repo.IdempotencyConflict:
                    raise _key_conflict(
                        "this Idempotency-Key was used for another record; use a new key for a new record"
                    ) from None

            row, created = await db.write(accept)
            if created:  # a refusal of the same content may have released the file since it was written
                await db.read(repo.ensure_record, sha, data, records)
            else:  # a concurrent post under the same key got there first
                check_same_request(row, principal.id, idempotency_key, meta)
        if not created and repo.rerunnable(row):
            # a repost of a diagnosis that failed on the service's side (cancelled, interrupted, its build failed):
            # run it again, under its own id, and answer as a first post
            rerun = await db.write(repo.rerun_diagnosis, row.id)
            if rerun is not None:
                row, created = rerun, True
        response.headers["Location"] = f"/v1/diagnoses/{row.id}"
        if not created:
            return await self.repeat(db, runner, settings, response, row, dedup)
        return await self.first(db, records, runner, settings, row, dedup)

    async def _correct_refusal(
        self,
        db: Database,
        records: Any,
        runner: Any,
        settings: Any,
        principal: Principal,
        response: Response,
        row: DiagnosisRow,
        checked: CheckedRecord,
        fields: list[str],
        data: bytes,
    ) -> Any:
        """A repost with other metadata of a record the analysis refused after its 202: a correction of the
        refused diagnosis (it supersedes it), with the bytes this post brings stored again."""
        await asyncio.to_thread(records.put, data)
        new, created = await accept_correction(db, records, principal, row, checked, fields)
        if new is None:
            raise _key_conflict("the diagnosis this post repeats was discarded meanwhile; post again")
        response.headers["Location"] = f"/v1/diagnoses/{new.id}"
        dedup = repo.dedup_key(row.asset_id, row.measured_at, row.record_sha256)
        if not created:  # a concurrent repost corrected it first: the record's current diagnosis
            return await self.repeat(db, runner, settings, response, new, dedup)
        # a refusal of the same content (the sweep) may have released the file since it was written
        await db.read(repo.ensure_record, new.record_sha256, data, records)
        return await self.first(db, records, runner, settings, new, dedup)

    # ---------------------------------------------------------------- the two answers
    async def first(self, db: Database, records: Any, runner: Any, settings: Any, row: DiagnosisRow, dedup: str) -> Any:
        """The answer to a request that created diagnosis ``row`` (a post, or a correction): wait for its job for
        the synchronous budget; 201 with the diagnosis when it ended, 202 with an ``Accepted`` while it runs, the
        refusal's 422 (and nothing kept) when the analysis refused it, 409 when it was cancelled."""
        # concurrent repeats of this request wait until it has decided its answer (they get the same)
        deciding = self.creating.setdefault(row.id, asyncio.Event())
        try:
            runner.wake()
            finished = await runner.wait(row.job_id, settings.sync_budget_s)
            fresh = await db.read(repo.get_diagnosis, row.id)
            if fresh is None:  # discarded meanwhile (a concurrent refusal of the same record)
                self._raise_remembered(dedup)
                raise _key_conflict("the diagnosis this post made was discarded meanwhile; post the record again")
            row = fresh
            if finished and row.status == "failed" and row.error and row.error.get("field"):
                # refused by the analysis while the client waited: a 4xx, and nothing kept
                self._remember_refusal(dedup, row.error)
                await db.write(repo.discard_diagnosis, row.id, records)
                raise refusal_problem(row.error)
        finally:
            self.creating.pop(row.id, None)
            deciding.set()
        if row.status == "failed" and _cancelled(row.error):
            # cancelled while the client waited: 409, as for simulations; the failed diagnosis stays, and posting
            # the record again runs it again
            raise _key_conflict(
                "the diagnosis was cancelled while the request waited; post the record again to run it again"
            )
        if row.status == "pending":
            return accepted_answer(row)
        return diagnosis_answer(row)

    async def repeat(
        self, db: Database, runner: Any, settings: Any, response: Response, row: DiagnosisRow, dedup: str
    ) -> Any:
        """The answer to a repeat of an earlier post: the first post's answer.

        A repeat of a diagnosis still pending waits on the same job, for the same budget, so that concurrent
        repeats get what the first gets: 200 with the diagnosis, 202 while it is still pending, or the refusal's
        422 when the analysis refused the record (the first post then discarded it)."""
        waited = False
        for _ in range(4):  # bounded: a first post that hangs cannot hold its repeats
            if not (row.status == "pending" or row.id in self.creating):
                break
            deciding = self.creating.get(row.id)
            if deciding is not None:  # its first post still waits: its answer is this one's
                try:
                    await asyncio.wait_for(deciding.wait(), settings.sync_budget_s + 10.0)
                except TimeoutError:
                    pass
            elif not waited:
                await runner.wait(row.job_id, settings.sync_budget_s)
                waited = True
            fresh = await db.read(repo.get_diagnosis, row.id)
            if fresh is None:
                self._raise_remembered(dedup)
                raise _key_conflict(
                    "the diagnosis this post repeats was refused and discarded meanwhile; post the record again "
                    "to see why"
                )
            row = fresh
            if row.id not in self.creating and (row.status != "pending" or waited):
                break
        if row.status == "pending":
            return accepted_answer(row)
        if (row.error or {}).get("field") and await db.read(repo.get_diagnosis, row.id) is None:
            # a refusal read just before its first post discarded it
            self._raise_remembered(dedup)
        response.status_code = 200
        return diagnosis_answer(row)

    # ---------------------------------------------------------------- refusals told to repeats
    def _remember_refusal(self, dedup: str, error: dict[str, Any]) -> None:
        now = time.monotonic()
        for key in [k for k, (at, _) in self.refusals.items() if now - at > REFUSAL_MEMORY_S]:
            self.refusals.pop(key, None)
        self.refusals[dedup] = (now, dict(error))

    def _raise_remembered(self, dedup: str) -> None:
        remembered = self.refusals.get(dedup)
        if remembered is not None:
            raise refusal_problem(remembered[1])
