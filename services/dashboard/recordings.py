"""Recordings the dashboard makes: start, stop, rotate by size, list, find for download.

Writes happen on the ingest thread; start/stop come from HTTP handlers; one lock orders them.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from shared.keys import Keys
from shared.mcap_writer import McapRecorder

_SAFE_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,200}\.mcap$")


class RecordingError(ValueError):
    """A recording request that cannot be honoured (bad name, already recording, ...)."""


class Recordings:
    """The recording directory and the recording in progress, if any."""

    def __init__(self, directory: Path, keys: Keys, flush_period_s: float, rotate_bytes: int,
                 metadata: dict[str, dict[str, str]] | None = None) -> None:
        self.directory, self.keys = directory, keys
        self.flush_period_s, self.rotate_bytes = flush_period_s, rotate_bytes
        self.metadata = metadata or {}
        self._lock = threading.Lock()
        self._current: McapRecorder | None = None
        self._base: str | None = None
        self._part = 0
        self.dropped = 0

    @property
    def current(self) -> McapRecorder | None:
        return self._current

    def start(self, path: Path | None = None) -> Path:
        """Start recording to ``path`` (default: a timestamped file in the directory)."""
        with self._lock:
            if self._current is not None:
                raise RecordingError(f"already recording to {self._current.path.name}")
            if path is None:
                path = self.directory / time.strftime("swarmpath-%Y%m%dT%H%M%S.mcap")
            self._base, self._part = str(path.with_suffix("")), 0
            self._current = McapRecorder(path, self.keys, self.flush_period_s, self.metadata)
            return path

    def stop(self) -> Path | None:
        """Finish the recording in progress; its path, or None if there was none."""
        with self._lock:
            rec, self._current = self._current, None
        if rec is None:
            return None
        rec.close()
        return rec.path

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        with self._lock:
            rec = self._current
            if rec is None:
                return
            rec.write(key, payload, log_time_ns)
            if rec.bytes_written() >= self.rotate_bytes:
                rec.close()
                self._part += 1
                self._current = McapRecorder(Path(f"{self._base}-{self._part:03d}.mcap"), self.keys,
                                             self.flush_period_s, self.metadata)

    def tick(self) -> None:
        """Flush the recording in progress if its flush period has passed."""
        with self._lock:
            if self._current is not None:
                self._current.maybe_flush()

    def list(self) -> list[dict[str, Any]]:
        """Every recording in the directory: name, size [bytes], messages, duration [s], whether active."""
        with self._lock:
            active = self._current.path.resolve() if self._current else None
            live_count = self._current.messages if self._current else 0
        out = []
        for path in sorted(self.directory.glob("*.mcap")):
            item: dict[str, Any] = {"name": path.name, "size_bytes": path.stat().st_size,
                                    "active": path.resolve() == active, "messages": None, "duration_s": None}
            if item["active"]:
                item["messages"] = live_count
            else:
                try:
                    with open(path, "rb") as f:
                        stats = make_reader(f).get_summary().statistics
                    item["messages"] = stats.message_count
                    item["duration_s"] = round((stats.message_end_time - stats.message_start_time) / 1e9, 3)
                except Exception:  # cut short by a crash: readable, but without a summary
                    pass
            out.append(item)
        return out

    def find(self, name: str) -> Path:
        """The recording called ``name`` in the directory (no paths, no tricks)."""
        if not _SAFE_NAME.match(name):
            raise RecordingError(f"{name!r} is not a recording name")
        path = self.directory / name
        if not path.is_file():
            raise FileNotFoundError(name)
        return path
