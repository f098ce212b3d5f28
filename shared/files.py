"""Reading small input files (scenarios, fleet files) with a size limit, so a huge or endless file is refused
rather than read."""

from __future__ import annotations

from pathlib import Path


def read_limited(path: str | Path, max_bytes: int, error: type[ValueError], what: str) -> bytes:
    """The bytes of ``path``; ``error`` (one line naming the file) if it cannot be read or is over ``max_bytes``."""
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: longer than {max_bytes} bytes, not {what}")
    return data
