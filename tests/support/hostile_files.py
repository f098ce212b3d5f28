"""Crafted MCAP files: small on disk, huge once decompressed (what a hostile recording looks like)."""

from __future__ import annotations

import io
from pathlib import Path

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message

MAGIC = b"\x89MCAP0\r\n"


def zip_bomb(path: Path, zeros: int = 1 << 30, claimed_size: int | None = None) -> int:
    """Write an MCAP whose one chunk holds a message and then ``zeros`` zero bytes (zstd: a few tens of KB);
    the chunk claims ``claimed_size`` uncompressed bytes (default: the truth). Returns the file's size."""
    inner = RecordBuilder()
    Channel(id=1, topic="swarm/drone/cf1/pose", message_encoding="msgpack", schema_id=0, metadata={}).write(inner)
    Message(channel_id=1, sequence=0, log_time=1, publish_time=1, data=b"").write(inner)
    head = inner.end()
    compressed = io.BytesIO()
    block = b"\0" * (1 << 20)
    with zstandard.ZstdCompressor(level=1).stream_writer(compressed, closefd=False, size=len(head) + zeros) as w:
        w.write(head)
        for _ in range(zeros // len(block)):
            w.write(block)
    out = RecordBuilder()
    Header(profile="", library="hostile").write(out)
    Chunk(message_start_time=0, message_end_time=0, compression="zstd", data=compressed.getvalue(),
          uncompressed_size=len(head) + zeros if claimed_size is None else claimed_size, uncompressed_crc=0).write(out)
    DataEnd(data_section_crc=0).write(out)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(out)
    path.write_bytes(MAGIC + out.end() + MAGIC)
    return path.stat().st_size
