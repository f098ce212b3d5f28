"""Dashboard settings."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class DashboardSettings:
    """Where to serve (host, port) and where to record (None: no recording)."""

    host: str = "127.0.0.1"
    port: int = 8080
    record_path: Path | None = None
    flush_period_s: float = 0.5
