"""Turn a motion-capture frame into per-drone poses. Pure: no Zenoh, deterministic."""

from __future__ import annotations

from shared.messages import SimTruth, Vec3

IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)


class SimMocap:
    """The ``sim`` source: a frame per new ground-truth sample, at most ``rate_hz`` frames per second."""

    def __init__(self, rate_hz: float = 100.0) -> None:
        self.min_interval_ns = int(1e9 / rate_hz)
        self.last_frame_ns: int | None = None

    def frame(self, truth: SimTruth) -> list[tuple[str, Vec3]] | None:
        """Poses ``(drone_id, position [m, world])`` for ``truth``, or None if it is old or too soon."""
        if self.last_frame_ns is not None and truth.stamp_ns - self.last_frame_ns < self.min_interval_ns * 0.5:
            return None
        self.last_frame_ns = truth.stamp_ns
        return list(zip(truth.ids, truth.positions, strict=True))
