"""``GET /api/swarm``, ``/api/services``, ``/api/scenario``."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request

router = APIRouter(tags=["swarm"])


@router.get("/api/swarm")
def swarm(request: Request) -> dict[str, Any]:
    """Latest pose, setpoint, status and link per drone (with ages [s]), the leader, the mission, services."""
    return request.app.state.swarm.swarm()


@router.get("/api/services")
def services(request: Request) -> list[dict[str, Any]]:
    """Every service instance seen through liveliness, alive or not."""
    return request.app.state.swarm.services()


@router.get("/api/scenario")
def scenario(request: Request) -> dict[str, Any]:
    """The scenario being flown: arena, obstacles, formation slots (what the page draws)."""
    if request.app.state.scenario is None:
        raise HTTPException(404, "the dashboard was started without --scenario")
    return request.app.state.scenario
