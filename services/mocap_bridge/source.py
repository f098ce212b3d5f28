"""The mocap bridge's port to a motion-capture system: a small protocol every pose source implements.

A source yields frames: a stamp (capture time where the system gives one, else arrival) [ns, this host's
clock] and the rigid bodies it saw, by name. The node maps names to drones and poles and publishes them.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from shared.messages import IDENTITY_QUATERNION, Quat, Vec3
from shared.scenario import MocapParams, Scenario


@dataclass(frozen=True)
class Body:
    """One rigid body in a frame: name, position [m, world], orientation quaternion (x, y, z, w)."""

    name: str
    position: Vec3
    orientation: Quat = IDENTITY_QUATERNION


@dataclass(frozen=True)
class Frame:
    stamp_ns: int
    bodies: tuple[Body, ...]


class SourceError(RuntimeError):
    """A pose source that cannot start or has stopped (unreachable system, lost connection); one line."""


class PoseSource(Protocol):
    name: str
    """What the source is, for the bridge's status: ``sim``, or the motion-capture system's type."""
    needs_truth: bool
    """True for the simulated source: the node feeds it the simulator's ``{ns}/sim/truth``."""

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: tuple[Vec3, ...]) -> None:
        """Ground truth from the simulator (only called when ``needs_truth``)."""

    def frames(self, now_ns: int) -> list[Frame]:
        """Frames ready by ``now_ns``, oldest first. Raises :class:`SourceError` if the source has died."""

    def wait_s(self, now_ns: int) -> float:
        """How long the node may sleep before the next frame could be ready [s]."""

    def close(self) -> None: ...


SourceFactory = Callable[[Scenario, list[str], MocapParams, argparse.Namespace], PoseSource]
"""Builds a source for the drones tracked, with the simulated effects and the bridge's parsed flags."""
