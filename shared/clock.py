"""This process's wall clock [ns since the Unix epoch], the one every stamp is read from.

``SWARMPATH_CLOCK_OFFSET_S`` shifts it (at most ``MAX_OFFSET_S`` either way): a lab rehearses a host whose
clock is off, and the tests run a service half a second ahead or behind the others, without touching the
machine's clock.
"""

from __future__ import annotations

import os
import sys
import time

ENV = "SWARMPATH_CLOCK_OFFSET_S"
MAX_OFFSET_S = 10.0


def _offset_ns() -> int:
    text = os.environ.get(ENV, "").strip()
    if not text:
        return 0
    try:
        offset = float(text)
    except ValueError:
        offset = float("nan")
    if not abs(offset) <= MAX_OFFSET_S:
        print(f"swarmpath: {ENV}={text!r} ignored (a number of seconds within +-{MAX_OFFSET_S:g})", file=sys.stderr)
        return 0
    return int(offset * 1e9)


OFFSET_NS = _offset_ns()


def wall_ns() -> int:
    """Now [ns since the Unix epoch] on this process's clock."""
    return time.time_ns() + OFFSET_NS
