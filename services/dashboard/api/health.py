"""``GET /api/health``."""

from __future__ import annotations

from fastapi import APIRouter, Request

router = APIRouter()


@router.get("/api/health")
def health(request: Request) -> dict[str, object]:
    """Liveness of the dashboard itself and what it has seen."""
    state = request.app.state.swarm
    recorder = request.app.state.recorder
    return {"status": "ok", "samples": state.samples, "bad_inputs": state.bad_inputs,
            "recording": str(recorder.path) if recorder else None,
            "recorded_messages": recorder.messages if recorder else 0}
