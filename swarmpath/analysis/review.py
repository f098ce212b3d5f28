"""``swarmpath review FILE.mcap [--port P]``: one recording in the dashboard's review page, with no router and no
bus: a timeline, the swarm at any moment, the events, plots (``services/dashboard/api/review.py``)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import uvicorn

from services.dashboard.app import create_app
from services.dashboard.recordings import RecordingUnavailable
from services.dashboard.review import FlightIndex, ReviewError
from services.dashboard.settings import DashboardSettings
from services.dashboard.state import SwarmState
from shared.keys import Keys


class OneRecording:
    """The dashboard's recordings as ``review`` serves them: this one file, nothing written."""

    current = None
    error = None
    dropped = 0

    def __init__(self, path: Path) -> None:
        self.path = path

    def list(self) -> list[dict[str, Any]]:
        return [{"name": self.path.name, "size_bytes": self.path.stat().st_size, "active": False,
                 "messages": None, "duration_s": None}]

    def find(self, name: str) -> Path:
        if name != self.path.name:
            raise FileNotFoundError(name)
        return self.path

    def start(self, _path: Path | None = None) -> Path:
        raise RecordingUnavailable("swarmpath review serves one recording; nothing records here")

    def stop(self) -> None:
        return None


def add_review_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", metavar="FILE.mcap")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (default %(default)s: this machine)")
    parser.add_argument("--port", type=int, default=8090, help="port (default %(default)s)")
    parser.add_argument("--t", type=float, default=0.0, help="the moment the printed address opens at [s]")


def review(args: argparse.Namespace) -> int:
    path = Path(args.recording)
    try:
        index = FlightIndex(path)  # read before serving: a bad file is one line, not a page that fails
    except ReviewError as exc:
        print(f"swarmpath review: {exc}", file=sys.stderr)
        return 2
    if not 0 < args.port < 65536:
        print("swarmpath review: --port must be 1-65535", file=sys.stderr)
        return 2
    settings = DashboardSettings(host=args.host, port=args.port)
    app = create_app(SwarmState(Keys(index.keys.ns), index.drones), settings, OneRecording(path))  # duck-typed
    app.state.indexes.prime(path, index)
    server = uvicorn.Server(uvicorn.Config(app, host=args.host, port=args.port, log_level="warning",
                                           access_log=False))
    thread = threading.Thread(target=server.run, name="review-http", daemon=True)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    thread.start()
    while not server.started:  # the address is printed once it answers: a ready line, not a promise
        if not thread.is_alive():
            print(f"swarmpath review: cannot serve on {args.host}:{args.port}", file=sys.stderr)
            return 1
        time.sleep(0.02)
    print(f"review of {path.name} ({index.duration_s:.1f} s, {len(index.drones)} drones): "
          f"http://{args.host}:{args.port}/review/{path.name}?t={args.t:g}", flush=True)
    while not stop.wait(0.5) and thread.is_alive():
        pass
    server.should_exit = True
    thread.join(timeout=5)
    return 0
