"""Reading SwarmPath MCAP recordings, including ones cut short by a crash."""

from __future__ import annotations

import dataclasses
import io
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import lz4.frame
import zstandard
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from shared import messages as m
from shared.keys import Keys
from shared.scenario import Scenario, scenario_from_text

log = logging.getLogger("swarmpath.recording")


class RecordingError(ValueError):
    """A file that is not a readable MCAP recording."""


@dataclass(frozen=True)
class Record:
    """One recorded sample: its key, receipt time [ns] and wire bytes."""

    topic: str
    log_time_ns: int
    data: bytes


MAX_CHUNK_BYTES = 64 * 1024 * 1024
"""Largest chunk a recording may decompress to [bytes]; ours are 256 KiB. A bigger one is refused unread."""
MAX_RECORD_BYTES = 64 * 1024 * 1024
"""Largest single MCAP record (a compressed chunk, a message) read into memory [bytes]."""


def _records(f: IO[bytes]) -> Iterator[object]:
    """The file's records in order, chunks emitted whole (not yet decompressed), sizes bounded."""
    return StreamReader(f, skip_magic=False, emit_chunks=True, record_size_limit=MAX_RECORD_BYTES).records


def _decompressed(chunk: Chunk, path: Path) -> Chunk:
    """``chunk`` with its data decompressed, never to more than ``MAX_CHUNK_BYTES`` whatever its frames claim."""
    if chunk.compression == "":
        return chunk
    if chunk.compression == "zstd":
        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as reader:
            data = reader.read(MAX_CHUNK_BYTES + 1)
    elif chunk.compression == "lz4":
        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=MAX_CHUNK_BYTES + 1)
    else:
        raise RecordingError(f"{path}: chunk compression {chunk.compression[:20]!r} is not zstd or lz4")
    if len(data) > MAX_CHUNK_BYTES:
        raise RecordingError(f"{path}: a chunk decompresses to more than {MAX_CHUNK_BYTES} bytes: "
                             "not a SwarmPath recording")
    return dataclasses.replace(chunk, compression="", data=data, uncompressed_size=len(data))


def read_records(path: str | Path) -> Iterator[Record]:
    """Every message in ``path`` in file order, streamed: at most one chunk in memory at a time, and no chunk
    that claims more than ``MAX_CHUNK_BYTES`` is decompressed. A file cut short (a crash) yields every
    complete record before the cut and stops there; a file that is not MCAP raises :class:`RecordingError`."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    with open(path, "rb") as f:
        topics: dict[int, str] = {}
        count = 0
        try:
            for record in _records(f):
                if isinstance(record, Chunk):
                    if record.uncompressed_size > MAX_CHUNK_BYTES:
                        raise RecordingError(f"{path}: a chunk of {record.uncompressed_size} bytes uncompressed, "
                                             f"more than {MAX_CHUNK_BYTES}: not a SwarmPath recording")
                    inner = breakup_chunk(_decompressed(record, path))
                else:
                    inner = [record]
                for item in inner:
                    if isinstance(item, Channel):
                        topics[item.id] = item.topic
                    elif isinstance(item, Message) and item.channel_id in topics:
                        count += 1
                        yield Record(topics[item.channel_id], item.log_time, item.data)
        except RecordingError:
            raise
        except Exception as exc:  # the mcap library raises several types on a cut or garbled tail
            if count == 0:
                raise RecordingError(f"{path}: not a readable MCAP file ({type(exc).__name__})") from None
            log.warning("%s: truncated recording, read %d messages before the cut", path, count)


SCENARIO_METADATA = "swarmpath.scenario"
"""MCAP metadata record holding the scenario a recording flew: {"name", "yaml", "namespace"}."""


def decoded_records(path: str | Path, keys: Keys) -> Iterator[tuple[Record, m.Message]]:
    """Each record of a contract topic (``keys``' namespace) in file order, with its message decoded; a record
    that does not decode (a foreign or damaged one) is skipped."""
    for rec in read_records(path):
        cls = keys.message_type(rec.topic)
        if cls is None:
            continue
        try:
            msg = m.decode(cls, rec.data)
        except m.DecodeError:
            continue
        yield rec, msg


def scenario_metadata(scenario_source: str, namespace: str) -> dict[str, dict[str, str]]:
    """The metadata a recorder writes so that ``report`` can read a recording on its own."""
    try:
        text = Path(scenario_source).read_text()
    except OSError:
        return {}
    return {SCENARIO_METADATA: {"yaml": text, "namespace": namespace, "file": scenario_source}}


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Every metadata record of ``path`` by name; works on files cut short by a crash too."""
    found: dict[str, dict[str, str]] = {}
    with open(path, "rb") as f:
        try:
            for record in _records(f):
                if isinstance(record, Metadata):
                    found[record.name] = dict(record.metadata)
        except Exception:  # a truncated tail: keep what came before it
            pass
    return found


def recorded_scenario(path: str | Path) -> tuple[Scenario | None, str]:
    """The scenario a recording stored (its ``SCENARIO_METADATA``; None if it has none) and its namespace;
    a stored scenario that does not validate raises ``ScenarioError``."""
    meta = read_metadata(path).get(SCENARIO_METADATA, {})
    namespace = meta.get("namespace", "swarm")
    if "yaml" not in meta:
        return None, namespace
    return scenario_from_text(meta["yaml"], f"{path} (stored scenario)"), namespace
