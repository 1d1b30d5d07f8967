"""Access: who the calling key is (``/v1/session``), so that a client shows only what the key may do."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, Field

from app.web.deps import AnyKey
from app.web.routes.common import PROBLEM_RESPONSES

router = APIRouter(prefix="/v1", tags=["access"])


class Session(BaseModel):
    name: str = Field(..., description="the key's name (`local` in an open service)", examples=["scada-wtg01"])
    scopes: list[str] = Field(
        ..., description="ingest, read, simulate, admin (admin holds every scope)", examples=[["ingest", "read"]]
    )
    assets: list[str] = Field(..., description="the assets the key may see; `*` for all", examples=[["WTG-01"]])
    open: bool = Field(..., description="the service runs without keys (loopback clients only)")


@router.get(
    "/session", summary="the calling key: its name, scopes and assets (any valid key)", responses=PROBLEM_RESPONSES
)
def get_session(principal: AnyKey) -> Session:
    return Session(
        name=principal.name, scopes=list(principal.scopes), assets=list(principal.assets), open=principal.anonymous
    )
