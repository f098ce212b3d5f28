"""MCAP recording of wire bytes: one channel per key, one JSON schema per message type.

Messages keep their msgpack bytes (message encoding ``msgpack``); the schema of each type
comes from :mod:`shared.messages`. Chunks are flushed every ``flush_period_s`` so a crash
loses at most that much; ``close()`` writes the summary and is safe to call twice.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import IO

from mcap.writer import CompressionType, Writer

from shared import messages as m
from shared.keys import Keys

MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"


class McapRecorder:
    """Writes samples to ``path``; one writer thread only (the dashboard's ingest thread)."""

    def __init__(self, path: Path, keys: Keys, flush_period_s: float = 0.5,
                 metadata: dict[str, dict[str, str]] | None = None, overwrite: bool = False) -> None:
        """``metadata``: named string maps written first (e.g. the scenario the run flew). Unless ``overwrite``
        (an output file the user named), the file is created exclusively: ``FileExistsError`` if it exists."""
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.keys = keys
        self.flush_period_s = flush_period_s
        self._file: IO[bytes] = open(path, "wb" if overwrite else "xb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        self._writer.start(profile="", library="swarmpath")
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, data)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._last_flush = time.monotonic()
        self.messages = 0
        self._closed = False

    def _channel(self, key: str) -> int:
        channel = self._channels.get(key)
        if channel is None:
            cls = self.keys.message_type(key)
            schema_id = 0
            if cls is not None:
                schema_id = self._schemas.get(cls.TYPE, 0)
                if not schema_id:
                    schema_id = self._writer.register_schema(f"swarmpath.{cls.TYPE}", SCHEMA_ENCODING,
                                                             m.json_schema_bytes(cls))
                    self._schemas[cls.TYPE] = schema_id
            channel = self._writer.register_channel(key, MESSAGE_ENCODING, schema_id)
            self._channels[key] = channel
            self._sequence[channel] = 0
        return channel

    def write(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """Record one sample as received at ``log_time_ns`` [ns, recorder's clock]."""
        if self._closed:
            return
        channel = self._channel(key)
        seq = self._sequence[channel]
        self._sequence[channel] = seq + 1
        self._writer.add_message(channel, log_time=log_time_ns, data=payload, publish_time=log_time_ns, sequence=seq)
        self.messages += 1
        self.maybe_flush()

    def bytes_written(self) -> int:
        """Size of the file so far [bytes] (what has reached it)."""
        return self._file.tell()

    def maybe_flush(self) -> None:
        """Close the current chunk if the flush period has passed (call at least that often)."""
        now = time.monotonic()
        if not self._closed and now - self._last_flush >= self.flush_period_s:
            self._writer.flush()
            self._last_flush = now

    def close(self) -> None:
        """Finish the file (summary and footer) and close it; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()

    def abandon(self) -> None:
        """Stop writing after a failed write (a full disk): try to finish the file, never raise. What reached
        the disk before stays readable (every complete chunk)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        except Exception:  # the disk is still full: the chunks already written are what we keep
            pass
        try:
            self._file.close()
        except OSError:
            pass

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
