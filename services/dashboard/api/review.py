"""Looking back on a recording: ``/review/{name}`` (the page) and ``/api/recordings/{name}/meta``, ``/state``,
``/events``, ``/series`` (what it asks, and what tools can). Each recording is read once into an index
(``review.FlightIndex``), kept while the file is unchanged (a few at a time)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import HTMLResponse

from services.dashboard.recordings import RecordingError
from services.dashboard.review import DEFAULT_POINTS, FlightIndex, ReviewError, decimate

router = APIRouter(tags=["review"])
PAGE = Path(__file__).resolve().parent.parent / "static" / "review.html"
KEPT_INDEXES = 4
"""Recordings whose index is kept in memory at once (a 50-drone minute takes some 60 MB)."""
MAX_POINTS = 20_000


class Indexes:
    """The indexes of the recordings asked about, rebuilt when a file changes (one being written grows)."""

    def __init__(self) -> None:
        self._kept: OrderedDict[Path, tuple[tuple[int, int], FlightIndex]] = OrderedDict()
        self._lock = threading.Lock()
        self._building: dict[Path, threading.Lock] = {}

    def prime(self, path: Path, index: FlightIndex) -> None:
        """Keep ``index``, built already, for ``path`` as it is now."""
        stat = path.stat()
        with self._lock:
            self._kept[path] = ((stat.st_mtime_ns, stat.st_size), index)

    def get(self, path: Path) -> FlightIndex:
        stat = path.stat()
        version = (stat.st_mtime_ns, stat.st_size)
        with self._lock:
            kept = self._kept.get(path)
            if kept is not None and kept[0] == version:
                self._kept.move_to_end(path)
                return kept[1]
            building = self._building.setdefault(path, threading.Lock())
        with building:  # one build per file at a time; others asking wait for it
            with self._lock:
                kept = self._kept.get(path)
                if kept is not None and kept[0] == version:
                    return kept[1]
            index = FlightIndex(path)
            with self._lock:
                self._kept[path] = (version, index)
                self._kept.move_to_end(path)
                while len(self._kept) > KEPT_INDEXES:
                    self._kept.popitem(last=False)
        return index


def _index(request: Request, name: str) -> FlightIndex:
    files = request.app.state.recordings
    if files is None:
        raise HTTPException(404, "recording is off on this dashboard")
    try:
        path = files.find(name)
    except RecordingError as exc:
        raise HTTPException(400, str(exc)) from None
    except FileNotFoundError:
        raise HTTPException(404, f"no recording {name[:80]!r}") from None
    try:
        return request.app.state.indexes.get(path)
    except ReviewError as exc:
        raise HTTPException(422, str(exc)) from None


@router.get("/review/{name}", response_class=HTMLResponse, include_in_schema=False)
def review_page(name: str) -> HTMLResponse:
    return HTMLResponse(PAGE.read_text())


@router.get("/api/recordings/{name}/meta")
def meta(request: Request, name: str) -> dict[str, Any]:
    """Duration [s], drones, scenario (name; ``scenario_view`` its arena and poles), mission window [s], series."""
    index = _index(request, name)
    return {**index.meta(), "scenario_view": request.app.state.scenario_view(index.scenario)}


@router.get("/api/recordings/{name}/state")
def state(request: Request, name: str, t: float = Query(..., description="seconds since the first message")
          ) -> dict[str, Any]:
    """The swarm at ``t`` [s]: the shape of ``/api/swarm`` (per drone pose, setpoint, status, link; leader, path)."""
    index = _index(request, name)
    try:
        return index.state(t)
    except ReviewError as exc:
        raise HTTPException(422, str(exc)) from None


@router.get("/api/recordings/{name}/events")
def events(request: Request, name: str) -> list[dict[str, Any]]:
    """Every event: ``{t [s], drone, kind, text}``, kinds safety, command, takeoff, landing, landed, mocap,
    service (a service instance appeared or vanished)."""
    return _index(request, name).event_list()


@router.get("/api/recordings/{name}/series")
def series(request: Request, name: str, series_name: str = Query(..., alias="name"),
           points: int = Query(DEFAULT_POINTS, ge=0, le=MAX_POINTS)) -> dict[str, Any]:
    """``{"t": [...], "values": [...]}`` (and ``labels``: the pair, for ``min_pair_distance_m``), decimated to
    about ``points`` (0: every point) keeping each bucket's minimum and maximum."""
    index = _index(request, name)
    try:
        t, values, labels = index.series(series_name)
    except ReviewError as exc:
        raise HTTPException(404, str(exc)) from None
    t, values, labels = decimate(t, values, labels, points)
    rounded = np.round(values.astype(float), 5)
    out: dict[str, Any] = {"name": series_name, "t": np.round(t.astype(float), 4).tolist(),
                           "values": [None if v != v else v for v in rounded.tolist()]}  # NaN: no value
    if labels is not None:
        out["labels"] = labels
    return out
