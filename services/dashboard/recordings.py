"""Recordings the dashboard makes: start, stop, rotate by size, list, find for download.

Writes happen on the dashboard's recorder thread (never the one that feeds the page); start/stop come from
HTTP handlers; one lock orders them. A recording can never hurt flight: a full disk, an unwritable
directory, the total size cap or the free-space floor stops it (``error`` says why, ``/api/health`` and the
page show it) and the dashboard goes on serving and commanding. Files are created exclusively, so two
recordings never share a name.
"""

from __future__ import annotations

import logging
import re
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from shared.keys import Keys
from shared.mcap_writer import McapRecorder
from shared.units import NS_PER_S

log = logging.getLogger("swarmpath.dashboard")

_SAFE_NAME = re.compile(r"[A-Za-z0-9_.\-]{1,200}\.mcap")
SPACE_CHECK_PERIOD_S = 1.0
MAX_NAME_TRIES = 100


class RecordingError(ValueError):
    """A recording request that cannot be honoured (bad name, already recording, ...)."""


class RecordingUnavailable(RecordingError):
    """Recording is impossible right now: the directory is unwritable, the disk full, a cap reached."""


@dataclass(frozen=True)
class StorageLimits:
    """Total size of every recording in the directory [bytes] and free space to leave on its disk [bytes]."""

    max_total_bytes: int = 8 * 1024**3
    min_free_bytes: int = 512 * 1024**2


class Recordings:
    """The recording directory and the recording in progress, if any."""

    def __init__(self, directory: Path, keys: Keys, flush_period_s: float, rotate_bytes: int,
                 metadata: dict[str, dict[str, str]] | None = None, limits: StorageLimits | None = None) -> None:
        self.directory, self.keys = directory, keys
        self.flush_period_s, self.rotate_bytes = flush_period_s, rotate_bytes
        self.metadata = metadata or {}
        self.limits = limits or StorageLimits()
        self._lock = threading.Lock()
        self._current: McapRecorder | None = None
        self._base: str | None = None
        self._part = 0
        self._closed_bytes = 0  # size of the other recordings in the directory when this one started
        self._last_space_check = 0.0
        self.dropped = 0
        self.error: str | None = None
        """Why recording stopped on its own (None while all is well or after a clean stop)."""

    @property
    def current(self) -> McapRecorder | None:
        return self._current

    def _space_problem(self, extra_bytes: int) -> str | None:
        """Why the directory cannot take ``extra_bytes`` more [bytes], or None."""
        total = self._closed_bytes + extra_bytes
        if total >= self.limits.max_total_bytes:
            return f"recordings reached their total size cap of {self.limits.max_total_bytes / 1e6:.0f} MB"
        free = shutil.disk_usage(self.directory).free
        if free < self.limits.min_free_bytes:
            floor_mb = self.limits.min_free_bytes / 1e6
            return f"free disk space {free / 1e6:.0f} MB is below the floor of {floor_mb:.0f} MB"
        return None

    def _directory_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.directory.glob("*.mcap") if p.is_file() and not p.is_symlink())

    def _open(self, path: Path) -> McapRecorder:
        return McapRecorder(path, self.keys, self.flush_period_s, self.metadata)

    def start(self, path: Path | None = None) -> Path:
        """Start recording to ``path`` (default: a new uniquely named file in the directory)."""
        with self._lock:
            if self._current is not None:
                raise RecordingError(f"already recording to {self._current.path.name}")
            try:
                self.directory.mkdir(parents=True, exist_ok=True)
                if path is not None:
                    path.parent.mkdir(parents=True, exist_ok=True)
                self._closed_bytes = self._directory_bytes()
                problem = self._space_problem(0)
                if problem is not None:
                    raise RecordingUnavailable(f"cannot record: {problem}")
                rec = self._open(path) if path is not None else self._open_unique()
            except FileExistsError:
                raise RecordingError(f"{path} exists; recordings are never overwritten") from None
            except OSError as exc:
                raise RecordingUnavailable(f"cannot record in {self.directory}: {exc.strerror or exc}") from None
            self._current, self.error = rec, None
            self._base, self._part = str(rec.path.with_suffix("")), 0
            return rec.path

    def _open_unique(self) -> McapRecorder:
        stamp = time.strftime("swarmpath-%Y%m%dT%H%M%S")
        for n in range(MAX_NAME_TRIES):
            try:
                return self._open(self.directory / (f"{stamp}.mcap" if n == 0 else f"{stamp}-{n}.mcap"))
            except FileExistsError:
                continue
        raise RecordingUnavailable(f"{MAX_NAME_TRIES} recordings named {stamp}* already exist")

    def stop(self) -> Path | None:
        """Finish the recording in progress; its path, or None if there was none."""
        with self._lock:
            rec, self._current = self._current, None
        if rec is None:
            return None
        try:
            rec.close()
        except OSError as exc:
            self.error = f"closing {rec.path.name} failed: {exc.strerror or exc}"
            log.error("recording %s", self.error)
        return rec.path

    def _fail(self, rec: McapRecorder, problem: str) -> None:
        """Stop recording because of ``problem`` (the lock is held): close what can be closed, say why."""
        self._current = None
        self.error = f"recording stopped: {problem}"
        log.error("%s (%s); the dashboard goes on without it", self.error, rec.path)
        rec.abandon()

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        with self._lock:
            rec = self._current
            if rec is None:
                return
            try:
                rec.write(key, payload, log_time_ns)
                size = rec.bytes_written()
                if size >= self.rotate_bytes:
                    rec.close()
                    self._closed_bytes += size
                    self._part += 1
                    self._current = self._open(Path(f"{self._base}-{self._part:03d}.mcap"))
            except OSError as exc:
                self._fail(self._current or rec, exc.strerror or str(exc))

    def tick(self) -> None:
        """Flush the recording in progress if its flush period has passed; check the caps now and then."""
        with self._lock:
            rec = self._current
            if rec is None:
                return
            try:
                rec.maybe_flush()
                now = time.monotonic()
                if now - self._last_space_check >= SPACE_CHECK_PERIOD_S:
                    self._last_space_check = now
                    problem = self._space_problem(rec.bytes_written())
                    if problem is not None:
                        self._fail(rec, problem)
                        return
            except OSError as exc:
                self._fail(rec, exc.strerror or str(exc))

    def list(self) -> list[dict[str, Any]]:
        """Every recording in the directory: name, size [bytes], messages, duration [s], whether active."""
        with self._lock:
            active = self._current.path.resolve() if self._current else None
            live_count = self._current.messages if self._current else 0
        out = []
        for path in sorted(self.directory.glob("*.mcap")):
            if path.is_symlink() or not path.is_file() or not _SAFE_NAME.fullmatch(path.name):
                continue
            item: dict[str, Any] = {"name": path.name, "size_bytes": path.stat().st_size,
                                    "active": path.resolve() == active, "messages": None, "duration_s": None}
            if item["active"]:
                item["messages"] = live_count
            else:
                try:
                    with open(path, "rb") as f:
                        stats = make_reader(f).get_summary().statistics
                    item["messages"] = stats.message_count
                    item["duration_s"] = round((stats.message_end_time - stats.message_start_time) / NS_PER_S, 3)
                except Exception:  # cut short by a crash: readable, but without a summary
                    pass
            out.append(item)
        return out

    def find(self, name: str) -> Path:
        """The recording called ``name`` in the directory: a plain file (no symlink), a whole-name match."""
        if not _SAFE_NAME.fullmatch(name):
            raise RecordingError(f"{name[:80]!r} is not a recording name")
        path = self.directory / name
        if path.is_symlink() or not path.is_file():
            raise FileNotFoundError(name)
        return path
