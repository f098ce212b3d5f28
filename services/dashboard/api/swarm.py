"""``GET /api/swarm`` and ``GET /api/services``."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

router = APIRouter()


@router.get("/api/swarm")
def swarm(request: Request) -> dict[str, Any]:
    """Latest pose, setpoint, status and link per drone (with ages [s]), the leader, and services."""
    return request.app.state.swarm.swarm()


@router.get("/api/services")
def services(request: Request) -> list[dict[str, Any]]:
    """Every service instance seen through liveliness, alive or not."""
    return request.app.state.swarm.services()
