"""``create_app``: the FastAPI application over a :class:`SwarmState`."""

from __future__ import annotations

from fastapi import FastAPI

from services.dashboard.api import health, swarm
from services.dashboard.state import SwarmState
from shared.mcap_writer import McapRecorder


def create_app(state: SwarmState, recorder: McapRecorder | None = None) -> FastAPI:
    """The dashboard app. The Zenoh side (the node) owns ``state`` and ``recorder``."""
    app = FastAPI(title="SwarmPath dashboard", version="0.1.0")
    app.state.swarm = state
    app.state.recorder = recorder
    app.include_router(health.router)
    app.include_router(swarm.router)
    return app
