"""The one time type of the service: an ISO 8601 time with a zone whose UTC form lies in the years the service
stores and compares. Every route (bodies, metadata, queries) and every command (``baseline set``,
``reanalyze``) takes its times through here, so that no time reaches ``astimezone`` or the database that
would overflow there.

``0001-01-01T00:00:00+01:00`` is a valid ISO 8601 time whose UTC form is before year 1, and
``9999-12-31T23:59:59-01:00`` one after year 9999: Python's ``datetime`` raises OverflowError converting
either, which was a 500 wherever a route converted a time the schema had let through.
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import AfterValidator, AwareDatetime

from model.errors import InputError

#: The span of times the service stores and compares: every stamp must convert to UTC inside it.
EARLIEST = dt.datetime(1900, 1, 1, tzinfo=dt.UTC)
LATEST = dt.datetime(9000, 1, 1, tzinfo=dt.UTC)


def iso_utc(value: dt.datetime | None) -> str | None:
    """``value`` as the service writes a time: ISO 8601 in UTC with ``Z`` (a naive stamp, as SQLite gives one
    back, is UTC); None stays None."""
    if value is None:
        return None
    aware = value if value.tzinfo else value.replace(tzinfo=dt.UTC)
    return aware.astimezone(dt.UTC).isoformat().replace("+00:00", "Z")


def in_utc(value: dt.datetime) -> dt.datetime | None:
    """``value`` in UTC, or None when it has no zone or lies outside [EARLIEST, LATEST)."""
    if value.tzinfo is None or value.utcoffset() is None:
        return None
    try:
        utc = value.astimezone(dt.UTC)
    except (OverflowError, ValueError):
        return None
    return utc if EARLIEST <= utc < LATEST else None


def why_not(value: dt.datetime) -> str | None:
    """Why ``value`` is not a time the service takes (no zone, or outside the span), or None when it is."""
    if value.tzinfo is None or value.utcoffset() is None:
        return "give a zone (e.g. 2026-12-01T00:00:00Z)"
    if in_utc(value) is None:
        return f"{value.isoformat()} is outside the years {EARLIEST.year}-{LATEST.year - 1} (in UTC)"
    return None


def in_the_future(value: dt.datetime, skew_s: float) -> str | None:
    """Why ``value`` is too late to be a measurement (later than now plus ``skew_s`` [s] of clock skew), or None."""
    now = dt.datetime.now(dt.UTC)
    if value > now + dt.timedelta(seconds=skew_s):
        return f"{value.isoformat()} is in the future (now {now.isoformat(timespec='seconds')})"
    return None


def _in_span(value: dt.datetime) -> dt.datetime:
    reason = why_not(value)
    if reason is not None:
        raise ValueError(reason)
    return value


#: A request's time: ISO 8601 with a zone, in the years 1900-8999 once in UTC (a 422 naming the field otherwise).
ServiceTime = Annotated[AwareDatetime, AfterValidator(_in_span)]


def parse_time(text: str, option: str) -> dt.datetime:
    """A command-line time (``--since``, ``--until``): ISO 8601 with a zone, in the service's span; an InputError
    naming ``option`` otherwise."""
    try:
        value = dt.datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise InputError(option, f"an ISO 8601 time with a zone such as 2026-01-01T00:00:00Z, not {text!r}") from None
    reason = why_not(value)
    if reason is not None:
        raise InputError(option, reason)
    return value
