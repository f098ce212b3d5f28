"""``create_app``: the FastAPI application over the dashboard's state, behind its :class:`Guard`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import FastAPI

from services.dashboard.api import cmd, health, live, page, recordings, review, swarm
from services.dashboard.guard import DoorCounters, Guard, allowed_hosts
from services.dashboard.recordings import Recordings
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState, scenario_view


def create_app(state: SwarmState, settings: DashboardSettings | None = None, recordings_: Recordings | None = None,
               send_command: Callable[[str, tuple[str, ...]], None] | None = None,
               scenario: dict[str, Any] | None = None) -> FastAPI:
    """The dashboard app. The Zenoh side (the node) owns ``state``, the recordings and the command sender."""
    settings = settings or DashboardSettings()
    app = FastAPI(title="SwarmPath dashboard", version="0.1.0")
    app.state.swarm = state
    app.state.recordings = recordings_
    app.state.token = settings.token
    app.state.scenario = scenario
    app.state.send_command = send_command
    app.state.indexes = review.Indexes()
    app.state.scenario_view = scenario_view
    for module in (health, swarm, cmd, recordings, review, live, page):
        app.include_router(module.router)
    app.state.door = DoorCounters()
    app.add_middleware(Guard, token=settings.token, hosts=allowed_hosts(settings.host, settings.allowed_hosts),
                       counters=app.state.door, max_ws_clients=settings.max_ws_clients)
    return app
