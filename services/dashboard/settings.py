"""Dashboard settings."""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class DashboardSettings:
    """Where to serve (host, port), the control token, where recordings go and which one starts at once
    (None: none until asked), and how often recordings are flushed [s] and rotated [bytes]."""

    host: str = "127.0.0.1"
    port: int = 8080
    token: str = field(default_factory=lambda: secrets.token_urlsafe(16))
    record_dir: Path = Path("runs")
    record_path: Path | None = None
    flush_period_s: float = 0.5
    rotate_bytes: int = 512 * 1024 * 1024
    update_hz: float = 25.0
