"""Periodic turns for many items (each drone's status or link heartbeat), spread over the period so that N
items never go out in one burst."""

from __future__ import annotations

import numpy as np


class Turns:
    """``count`` items, each due once per ``period`` (any time unit, the same as the ``now`` passed in)."""

    def __init__(self, count: int, period: float) -> None:
        self.count, self.period = count, period
        self._due: np.ndarray | None = None

    def due(self, now: float) -> np.ndarray:
        """(count,) bool: the items whose turn has come at ``now``; their next turn is a period later. The
        first call spreads the items' turns evenly over the period from ``now``."""
        if self._due is None:
            self._due = now + self.period * np.arange(self.count) / max(self.count, 1)
        due = now >= self._due
        self._due[due] = now + self.period
        return due
