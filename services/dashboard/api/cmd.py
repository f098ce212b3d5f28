"""``POST /api/cmd/{command}``: mission commands (bearer token required)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException, Request
from pydantic import BaseModel, Field

from services.dashboard.api.auth import require_token
from shared.keys import check_name
from shared.messages import MissionCommand
from shared.scenario import MAX_DRONES

router = APIRouter(tags=["control"])


class CommandBody(BaseModel):
    """Which drones the command is for; empty or absent means all."""

    drones: list[str] = Field(default_factory=list, max_length=MAX_DRONES)


@router.post("/api/cmd/{command}", dependencies=[Depends(require_token)])
def command(request: Request, command: MissionCommand,
            body: CommandBody | None = None) -> dict[str, object]:
    """Send ``command`` on ``{ns}/cmd``."""
    drones = (body.drones if body else [])
    try:
        for d in drones:
            check_name("drone id", d)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    if request.app.state.send_command is None:
        raise HTTPException(503, "this dashboard is not connected to a swarm")
    request.app.state.send_command(command, tuple(drones))
    return {"sent": command, "drones": drones}
