"""``GET /api/health``."""

from __future__ import annotations

from fastapi import APIRouter, Request

router = APIRouter(tags=["health"])


@router.get("/api/health")
def health(request: Request) -> dict[str, object]:
    """Liveness of the dashboard itself and what it has seen and recorded."""
    state, recordings = request.app.state.swarm, request.app.state.recordings
    current = recordings.current if recordings else None
    return {"status": "ok", "samples": state.samples, "bad_inputs": state.bad_inputs,
            "recording": current.path.name if current else None,
            "recorded_messages": current.messages if current else 0,
            "dropped_samples": recordings.dropped if recordings else 0}
