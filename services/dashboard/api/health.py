"""``GET /api/health``."""

from __future__ import annotations

from fastapi import APIRouter, Request

router = APIRouter(tags=["health"])


@router.get("/api/health")
def health(request: Request) -> dict[str, object]:
    """Liveness of the dashboard itself, what it has seen and recorded, what it refused, and why recording
    stopped if it stopped on its own (``recording_error``: a full disk, a cap, an unwritable directory)."""
    state, recordings, door = request.app.state.swarm, request.app.state.recordings, request.app.state.door
    current = recordings.current if recordings else None
    return {"status": "ok", "samples": state.samples, "bad_inputs": state.bad_inputs,
            "ignored_samples": state.ignored,
            "recording": current.path.name if current else None,
            "recorded_messages": current.messages if current else 0,
            "recording_error": recordings.error if recordings else None,
            "dropped_samples": recordings.dropped if recordings else 0,
            "live_clients": door.ws_clients, "refused_requests": door.refused}
