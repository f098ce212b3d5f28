"""Reading SwarmPath MCAP recordings, including ones cut short by a crash."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import NonSeekingReader, make_reader

log = logging.getLogger("swarmpath.recording")


class RecordingError(ValueError):
    """A file that is not a readable MCAP recording."""


@dataclass(frozen=True)
class Record:
    """One recorded sample: its key, receipt time [ns] and wire bytes."""

    topic: str
    log_time_ns: int
    data: bytes


def read_records(path: str | Path) -> Iterator[Record]:
    """Every message in ``path`` in file order. A file without a footer (a crash) yields every
    complete chunk and stops there."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            items = list(reader.iter_messages(log_time_order=False))
        except Exception:
            items = None
        if items is not None:
            for _schema, channel, message in items:
                yield Record(channel.topic, message.log_time, message.data)
            return
        f.seek(0)
        count = 0
        try:
            for _schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                count += 1
                yield Record(channel.topic, message.log_time, message.data)
        except Exception as exc:
            if count == 0:
                raise RecordingError(f"{path}: not a readable MCAP file ({type(exc).__name__})") from None
            log.warning("%s: truncated recording, read %d messages before the cut", path, count)


SCENARIO_METADATA = "swarmpath.scenario"
"""MCAP metadata record holding the scenario a recording flew: {"name", "yaml", "namespace"}."""


def scenario_metadata(scenario_source: str, namespace: str) -> dict[str, dict[str, str]]:
    """The metadata a recorder writes so that ``report`` can read a recording on its own."""
    try:
        text = Path(scenario_source).read_text()
    except OSError:
        return {}
    return {SCENARIO_METADATA: {"yaml": text, "namespace": namespace, "file": scenario_source}}


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Every metadata record of ``path`` by name; works on files cut short by a crash too."""
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    found: dict[str, dict[str, str]] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Metadata):
                    found[record.name] = dict(record.metadata)
        except Exception:  # a truncated tail: keep what came before it
            pass
    return found
