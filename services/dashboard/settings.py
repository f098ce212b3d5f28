"""Dashboard settings."""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field
from pathlib import Path

from services.dashboard.recordings import StorageLimits


@dataclass(frozen=True)
class DashboardSettings:
    """Where to serve (host, port) and under which other names (``allowed_hosts``, besides loopback and the
    bound address), the control token and whether we made it up (then it is printed), where recordings go
    and which one starts at once (``record_path``, or with ``record_now`` a new one in the directory; else
    none until asked), how often recordings are flushed [s] and rotated [bytes], their storage limits, the
    page's update rate [Hz] and how many live clients may watch."""

    host: str = "127.0.0.1"
    port: int = 8080
    token: str = field(default_factory=lambda: secrets.token_urlsafe(16))
    token_generated: bool = True
    allowed_hosts: tuple[str, ...] = ()
    record_dir: Path = Path("runs")
    record_path: Path | None = None
    record_now: bool = False
    flush_period_s: float = 0.5
    rotate_bytes: int = 512 * 1024 * 1024
    storage: StorageLimits = field(default_factory=StorageLimits)
    update_hz: float = 10.0
    """Live page updates per second at most: a 50-drone page's drawing is most of a browser's cost, and 10
    a second is smooth (docs/speed.md has the cost at 10 and 25)."""
    max_ws_clients: int = 16
