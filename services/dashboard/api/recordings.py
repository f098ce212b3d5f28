"""``/api/recordings``: list, download, start, stop."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import FileResponse

from services.dashboard.api.auth import require_token
from services.dashboard.recordings import RecordingError, RecordingUnavailable

router = APIRouter(tags=["recordings"])


def _recordings(request: Request):
    rec = request.app.state.recordings
    if rec is None:
        raise HTTPException(404, "recording is off on this dashboard")
    return rec


@router.get("/api/recordings")
def list_recordings(request: Request) -> list[dict[str, Any]]:
    """Every recording: name, size [bytes], message count, duration [s], whether it is being written."""
    return _recordings(request).list()


@router.get("/api/recordings/{name}")
def download(request: Request, name: str) -> FileResponse:
    """The MCAP file ``name``."""
    try:
        path = _recordings(request).find(name)
    except RecordingError as exc:
        raise HTTPException(400, str(exc)) from None
    except FileNotFoundError:
        raise HTTPException(404, f"no recording {name!r}") from None
    return FileResponse(path, media_type="application/octet-stream", filename=name)


@router.post("/api/recordings/start", dependencies=[Depends(require_token)])
def start(request: Request) -> dict[str, str]:
    try:
        path = _recordings(request).start()
    except RecordingUnavailable as exc:
        raise HTTPException(503, str(exc)) from None
    except RecordingError as exc:
        raise HTTPException(409, str(exc)) from None
    return {"recording": path.name}


@router.post("/api/recordings/stop", dependencies=[Depends(require_token)])
def stop(request: Request) -> dict[str, str | None]:
    path = _recordings(request).stop()
    if path is None:
        raise HTTPException(409, "not recording")
    return {"stopped": path.name}
