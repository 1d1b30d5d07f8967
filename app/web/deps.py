"""The routes' dependencies as ``Annotated`` aliases: settings, the job runner, the caller's key by scope."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.access.auth import Principal, require
from app.core.settings import Settings
from app.jobs import JobRunner


def _settings(request: Request) -> Settings:
    return request.app.state.settings


def _runner(request: Request) -> JobRunner:
    return request.app.state.runner


SettingsDep = Annotated[Settings, Depends(_settings)]
RunnerDep = Annotated[JobRunner, Depends(_runner)]
#: the caller, whatever its scopes (a valid key; the job routes check ownership themselves)
AnyKey = Annotated[Principal, Depends(require(None))]
ReadKey = Annotated[Principal, Depends(require("read"))]
IngestKey = Annotated[Principal, Depends(require("ingest"))]
SimulateKey = Annotated[Principal, Depends(require("simulate"))]
