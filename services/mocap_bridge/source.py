"""The mocap bridge's port to a motion-capture system: a small protocol every pose source implements.

A source yields frames: a stamp (capture time where the system gives one, else arrival) [ns, this host's
clock] and the rigid bodies it saw, by name, as arrays (one row per body: a frame of 50 drones is a few
array operations, not 50 objects). The node maps names to drones and poles and publishes them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shared.messages import IDENTITY_QUATERNION, Quat, Vec3, as_rows
from shared.scenario import MocapParams, Scenario


@dataclass(frozen=True)
class Body:
    """One rigid body in a frame: name, position [m, world], orientation quaternion (x, y, z, w)."""

    name: str
    position: Vec3
    orientation: Quat = IDENTITY_QUATERNION


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame: its stamp [ns], the bodies' names, positions (N, 3) [m, world] and orientation quaternions
    (N, 4) (x, y, z, w), row i for ``names[i]``; the arrays are read-only (a frame is shared, never changed)."""

    stamp_ns: int
    names: tuple[str, ...]
    positions: np.ndarray
    orientations: np.ndarray

    @classmethod
    def of(cls, stamp_ns: int, names: Sequence[str], positions: object, orientations: object | None = None) -> Frame:
        """A frame from rows in any form (lists, tuples, arrays); orientations default to the identity."""
        names = tuple(names)
        if orientations is None:
            orientations = np.tile(IDENTITY_QUATERNION, (len(names), 1))
        frame = cls(stamp_ns, names, as_rows(positions, 3), as_rows(orientations, 4))
        if not len(frame.names) == len(frame.positions) == len(frame.orientations):
            raise ValueError(f"{len(names)} names, {len(frame.positions)} positions, "
                             f"{len(frame.orientations)} orientations")
        return frame

    @classmethod
    def of_bodies(cls, stamp_ns: int, bodies: Iterable[Body]) -> Frame:
        bodies = tuple(bodies)
        return cls.of(stamp_ns, [b.name for b in bodies], [b.position for b in bodies],
                      [b.orientation for b in bodies])

    @property
    def bodies(self) -> tuple[Body, ...]:
        """The frame as one :class:`Body` per row (for tools and tests; the node works on the arrays)."""
        return tuple(Body(name, tuple(p), tuple(q)) for name, p, q in
                     zip(self.names, self.positions.tolist(), self.orientations.tolist(), strict=True))


class SourceError(RuntimeError):
    """A pose source that cannot start or has stopped (unreachable system, lost connection); one line."""


class PoseSource(Protocol):
    name: str
    """What the source is, for the bridge's status: ``sim``, or the motion-capture system's type."""
    needs_truth: bool
    """True for the simulated source: the node feeds it the simulator's ``{ns}/sim/truth``."""

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: np.ndarray) -> None:
        """Ground truth from the simulator, positions (N, 3) [m, world] (only called when ``needs_truth``)."""

    def frames(self, now_ns: int) -> list[Frame]:
        """Frames ready by ``now_ns``, oldest first. Raises :class:`SourceError` if the source has died."""

    def wait_s(self, now_ns: int) -> float:
        """How long the node may sleep before the next frame could be ready [s]."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class SourceOptions:
    """What the mocap bridge's flags say about a real system: its type, its server, libmotioncapture's extra
    settings (``KEY=VALUE`` items)."""

    type: str | None = None
    hostname: str | None = None
    settings: tuple[str, ...] = ()


SourceFactory = Callable[[Scenario, list[str], MocapParams, SourceOptions], PoseSource]
"""Builds a source for the drones tracked, with the simulated effects and the bridge's options."""
