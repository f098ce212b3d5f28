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

from shared.scenario import MocapParams


class SimMocap:
    """Frames of the drones ``ids`` (those this bridge tracks) from ground-truth samples."""

    def __init__(self, ids: list[str], effects: MocapParams | None = None) -> None:
        self.ids = list(ids)
        self.effects = effects or MocapParams()
        self.rng = np.random.default_rng(self.effects.seed)
        self.period_ns = int(1e9 / self.effects.rate_hz)
        self.next_capture_ns: int | None = None
        self.dropout_left = np.zeros(len(ids), dtype=int)
        self.pending: deque[tuple[int, int, list[tuple[str, tuple[float, float, float]]]]] = deque()
        self.dropped = 0

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: tuple[tuple[float, ...], ...]) -> None:
        """Take a frame of a truth sample stamped ``stamp_ns`` if a frame is due (frames keep to the
        ``rate_hz`` grid on average; the truth must come at least that fast)."""
        if self.next_capture_ns is not None and stamp_ns < self.next_capture_ns:
            return
        behind = self.next_capture_ns is None or stamp_ns - self.next_capture_ns >= self.period_ns
        self.next_capture_ns = (stamp_ns if behind else self.next_capture_ns) + self.period_ns
        truth = dict(zip(ids, positions, strict=True))
        e = self.effects
        starts = self.rng.random(len(self.ids)) < e.dropout_prob
        noise = self.rng.normal(0.0, e.noise_m, (len(self.ids), 3)) if e.noise_m > 0 else np.zeros((len(self.ids), 3))
        self.dropout_left = np.where((self.dropout_left == 0) & starts, e.dropout_burst, self.dropout_left)
        frame = []
        for k, drone in enumerate(self.ids):
            if self.dropout_left[k] > 0:
                self.dropout_left[k] -= 1
                self.dropped += 1
                continue
            if drone in truth:
                p = np.asarray(truth[drone]) + noise[k]
                frame.append((drone, (float(p[0]), float(p[1]), float(p[2]))))
        self.pending.append((stamp_ns + int(e.latency_s * 1e9), stamp_ns, frame))

    def due(self, now_ns: int) -> list[tuple[int, list[tuple[str, tuple[float, float, float]]]]]:
        """Frames whose latency has passed by ``now_ns``: (capture stamp [ns], [(id, position [m, world])])."""
        out = []
        while self.pending and self.pending[0][0] <= now_ns:
            _, stamp, frame = self.pending.popleft()
            out.append((stamp, frame))
        return out

    def next_release_ns(self) -> int | None:
        return self.pending[0][0] if self.pending else None
