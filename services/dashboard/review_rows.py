"""The review's per-drone samples (poses, setpoints), gathered a message at a time as blocks of rows and kept
as one array per drone: some 20-50 bytes a sample, where Python lists of lists took several hundred (an hour
of 50 drones at 100 Hz is 18 million poses and as many setpoints). Pure: NumPy only."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

PAIR_BLOCK_FRAMES = 256
"""Frames whose pair distances are computed at once (50 drones: 1225 pairs a frame)."""


@dataclass(frozen=True)
class DroneRows:
    """One drone's samples in receipt order: receipt times [s] and rows (``width`` values each)."""

    t: np.ndarray
    rows: np.ndarray

    def last_at(self, t: float) -> int:
        """Index of the last sample received at or before ``t`` [s], or -1."""
        return int(np.searchsorted(self.t, t, side="right")) - 1


class RowLog:
    """Samples of many drones, added a message at a time (a frame, a batch, one pose), split per drone once
    :meth:`finish` is called."""

    def __init__(self, drones: int, width: int, dtype: type = np.float64, frames: bool = True) -> None:
        """``frames``: keep the stamps, for :meth:`complete_frames` (the poses' pair distances)."""
        self.drones, self.width, self.dtype, self.frames = drones, width, dtype, frames
        self._t: list[float] = []  # per message
        self._stamp: list[int] = []
        self._count: list[int] = []
        self._who: list[np.ndarray] = []
        self._rows: list[np.ndarray] = []
        self.per_drone: list[DroneRows] = []
        self._sorted: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, t: float, stamp_ns: int, who: np.ndarray, rows: np.ndarray) -> None:
        """Rows for drones ``who`` (their indices) received at ``t`` [s], carrying stamp ``stamp_ns``."""
        if not len(who):
            return
        self._t.append(t)
        self._stamp.append(stamp_ns)
        self._count.append(len(who))
        self._who.append(who)
        self._rows.append(np.asarray(rows, dtype=self.dtype).reshape(len(who), self.width))

    def finish(self) -> None:
        """Split the blocks per drone (each in receipt order); the blocks are let go."""
        t, stamp, who, rows = self._joined()
        self._t, self._stamp, self._count, self._who, self._rows = [], [], [], [], []
        order = np.lexsort((t, who))  # by drone, then by receipt time (stable: file order breaks ties)
        counts = np.bincount(who, minlength=self.drones)
        edges = np.concatenate([[0], np.cumsum(counts)])
        t, rows = t[order], rows[order]
        self.per_drone = [DroneRows(t[lo:hi], rows[lo:hi]) for lo, hi in itertools.pairwise(edges.tolist())]
        if self.frames:
            self._sorted = (stamp[order], who[order], t, rows)

    def _joined(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if not self._t:
            return (np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32),
                    np.zeros((0, self.width), dtype=self.dtype))
        counts = np.array(self._count)
        return (np.repeat(np.array(self._t), counts), np.repeat(np.array(self._stamp, dtype=np.int64), counts),
                np.concatenate(self._who).astype(np.int32), np.concatenate(self._rows))

    def complete_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """The stamps every drone was seen at (as the summary measures pairs): for each, the latest receipt
        of its poses [s], and the positions (F, N, width) in drone order; a drone seen twice at one stamp
        counts once, its last sample."""
        assert self._sorted is not None, "finish() first, on a log that keeps its frames"
        stamp, who, t, rows = self._sorted
        order = np.lexsort((t, who, stamp))  # by stamp, then drone, then receipt
        stamp, who, t, rows = stamp[order], who[order], t[order], rows[order]
        last = np.ones(len(stamp), dtype=bool)  # the last sample of each (stamp, drone)
        last[:-1] = (stamp[1:] != stamp[:-1]) | (who[1:] != who[:-1])
        stamp, t, rows = stamp[last], t[last], rows[last]
        if not len(stamp):
            return np.zeros(0), np.zeros((0, self.drones, self.width))
        starts = np.flatnonzero(np.concatenate([[True], stamp[1:] != stamp[:-1]]))
        sizes = np.diff(np.concatenate([starts, [len(stamp)]]))
        whole = sizes == self.drones
        keep = np.repeat(whole, sizes)
        times = np.maximum.reduceat(t, starts)[whole]
        return times, rows[keep].reshape(-1, self.drones, self.width)


def closest_pairs(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame of ``positions`` (F, N, 3): the smallest distance between two drones [m] and which pair (its
    index in ``np.triu_indices(N, 1)``), a block of frames at a time."""
    n = positions.shape[1]
    first, second = np.triu_indices(n, k=1)
    values, which = np.empty(len(positions)), np.empty(len(positions), dtype=int)
    for lo in range(0, len(positions), PAIR_BLOCK_FRAMES):
        block = positions[lo:lo + PAIR_BLOCK_FRAMES]
        dist = np.linalg.norm(block[:, first] - block[:, second], axis=2)  # (F, pairs)
        which[lo:lo + len(block)] = dist.argmin(axis=1)
        values[lo:lo + len(block)] = dist[np.arange(len(block)), which[lo:lo + len(block)]]
    return values, which
