"""The routes' dependencies as ``Annotated`` aliases: settings, the database, the record store, the job runner,
the answers of a post, and the caller's key by scope."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from app.access.auth import Principal, require
from app.core.settings import Settings
from app.jobs import JobRunner
from app.persistence.blobs import BlobStore, RecordStore
from app.web.answers import PostAnswers
from app.web.database import Database


def _settings(request: Request) -> Settings:
    found: Settings = request.app.state.settings  # app.state is untyped: the application sets it at start
    return found


def _database(request: Request) -> Database:
    return Database(request.app.state.sessionmaker, request.app.state.writer)


def _records(request: Request) -> RecordStore:
    found: RecordStore = request.app.state.records  # app.state is untyped: the application sets it at start
    return found


def _blobs(request: Request) -> BlobStore:
    found: BlobStore = request.app.state.blobs  # app.state is untyped: the application sets it at start
    return found


def _runner(request: Request) -> JobRunner:
    found: JobRunner = request.app.state.runner  # app.state is untyped: the application sets it at start
    return found


def _answers(request: Request) -> PostAnswers:
    found: PostAnswers = request.app.state.answers  # app.state is untyped: the application sets it at start
    return found


SettingsDep = Annotated[Settings, Depends(_settings)]
DatabaseDep = Annotated[Database, Depends(_database)]
RecordsDep = Annotated[RecordStore, Depends(_records)]
BlobsDep = Annotated[BlobStore, Depends(_blobs)]
RunnerDep = Annotated[JobRunner, Depends(_runner)]
AnswersDep = Annotated[PostAnswers, Depends(_answers)]
#: the caller, whatever its scopes (a valid key; the job routes check ownership themselves)
AnyKey = Annotated[Principal, Depends(require(None))]
ReadKey = Annotated[Principal, Depends(require("read"))]
IngestKey = Annotated[Principal, Depends(require("ingest"))]
SimulateKey = Annotated[Principal, Depends(require("simulate"))]
