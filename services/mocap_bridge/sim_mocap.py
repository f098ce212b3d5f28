"""Simulated motion capture: ground truth in, drone poses out, with a real system's effects.

Pure: no Zenoh, time passed in, seeded. Effects (all optional, defaults a good VICON-like system):
frame rate (captures at most ``rate_hz``), position noise (Gaussian, ``noise_m`` standard deviation
per axis), latency (a frame is released ``latency_s`` after capture; its stamp stays the capture
time) and dropouts (each drone, each frame, starts a run of ``dropout_burst`` missing frames with
probability ``dropout_prob``).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from services.mocap_bridge.source import Frame
from shared.scenario import MocapParams
from shared.units import NS_PER_S


class SimMocap:
    """Frames of the drones ``ids`` (those this bridge tracks) from ground-truth samples."""

    def __init__(self, ids: list[str], effects: MocapParams | None = None) -> None:
        self.ids = tuple(ids)
        self.effects = effects or MocapParams()
        self.rng = np.random.default_rng(self.effects.seed)
        self.period_ns = int(NS_PER_S / self.effects.rate_hz)
        self.next_capture_ns: int | None = None
        self.dropout_left = np.zeros(len(ids), dtype=int)
        self._ids_array = np.array(self.ids, dtype=object)
        self._rows_for: tuple[tuple[str, ...], np.ndarray] | None = None
        self.pending: deque[tuple[int, Frame]] = deque()
        """Frames captured, not yet released: (release time [ns], frame)."""
        self.dropped = 0

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: np.ndarray) -> None:
        """Take a frame of a truth sample stamped ``stamp_ns`` if a frame is due (frames keep to the
        ``rate_hz`` grid on average; the truth must come at least that fast)."""
        if self.next_capture_ns is not None and stamp_ns < self.next_capture_ns:
            return
        behind = self.next_capture_ns is None or stamp_ns - self.next_capture_ns >= self.period_ns
        self.next_capture_ns = (stamp_ns if behind else self.next_capture_ns) + self.period_ns
        if len(ids) != len(positions):
            raise ValueError(f"{len(ids)} ids but {len(positions)} positions")
        rows = self._rows_of(ids)
        e = self.effects
        starts = self.rng.random(len(self.ids)) < e.dropout_prob
        noise = self.rng.normal(0.0, e.noise_m, (len(self.ids), 3)) if e.noise_m > 0 else np.zeros((len(self.ids), 3))
        left = np.where((self.dropout_left == 0) & starts, e.dropout_burst, self.dropout_left)
        missing = left > 0
        self.dropped += int(np.count_nonzero(missing))
        self.dropout_left = np.where(missing, left - 1, left)
        shown = ~missing & (rows >= 0)
        truth = np.asarray(positions, dtype=float).reshape(-1, 3)
        names = self.ids if shown.all() else tuple(self._ids_array[shown].tolist())
        frame = Frame.of(stamp_ns, names, truth[rows[shown]] + noise[shown])
        self.pending.append((stamp_ns + int(e.latency_s * NS_PER_S), frame))

    def _rows_of(self, ids: tuple[str, ...]) -> np.ndarray:
        """For each tracked drone, its row in a truth sample listing ``ids`` (-1: not in it); the same ids
        come with every sample, so this is worked out once."""
        if self._rows_for is None or self._rows_for[0] != ids:
            where = {drone: row for row, drone in enumerate(ids)}
            self._rows_for = (ids, np.array([where.get(drone, -1) for drone in self.ids], dtype=int))
        return self._rows_for[1]

    def due(self, now_ns: int) -> list[Frame]:
        """Frames whose latency has passed by ``now_ns``, stamped with their capture time."""
        out = []
        while self.pending and self.pending[0][0] <= now_ns:
            out.append(self.pending.popleft()[1])
        return out

    def next_release_ns(self) -> int | None:
        return self.pending[0][0] if self.pending else None
