"""The radio bridge's port to the drones: a small protocol every backend implements, and the registry
``--backend`` picks from (the way Crazyswarm2's server swaps its ``sim`` and ``cflib`` backends).

The radio core (``core.py``) speaks to drones only through this: commands, setpoints, forwarding mocap
poses, stepping, and a snapshot per drone. The safety rules sit in front of it, whatever the backend.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from shared.scenario import Scenario


@dataclass(frozen=True)
class DroneSnapshot:
    """One drone as its backend reports it: flight state (one of ``DRONE_STATES``), battery [V], radio link
    quality [0..1], why its state last changed (empty if commanded normally) and the link's round trip [s]
    (0: unknown)."""

    state: str
    battery_v: float
    link_quality: float
    reason: str
    link_latency_s: float = 0.0


@dataclass(frozen=True)
class Preflight:
    """One real drone before a flight, as its link says (``swarmpath check``): battery [V] (None: not heard),
    link quality [0..1] and round trip [s], the supervisor states set, and what is wrong (empty: ready)."""

    drone_id: str
    uri: str
    connected: bool
    battery_v: float | None
    link_quality: float
    link_latency_s: float
    supervisor: tuple[str, ...]
    problems: tuple[str, ...]


@dataclass(frozen=True)
class Truth:
    """Ground truth of simulated drones (only a simulator has it): positions [m, world], velocities [m/s, world]."""

    ids: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray


class DroneBackend(Protocol):
    """Drones ``ids`` (the scenario's, in order), commanded and reported by their index in ``ids`` (the radio
    core turns the ids of a command into indices once). What only some backends can do is a capability of its
    own: :class:`HasTruth` (a simulator), :class:`HasReadiness` (real drones)."""

    ids: list[str]
    index: dict[str, int]

    def command(self, name: str, idx: Sequence[int], reason: str = "") -> None:
        """``takeoff``, ``land`` or ``estop`` for drones ``idx``; ``reason`` into their status. ``start`` and
        ``pause`` are the planner's and change nothing here."""

    def hold(self, i: int, reason: str, at: np.ndarray | None = None) -> None:
        """Drone ``i`` holds where it is, or at ``at`` [m, world], until further setpoints (or a landing)."""

    def set_setpoints(self, idx: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Drones ``idx`` (k,) track ``positions`` (k, 3) [m, world] with ``velocities`` (k, 3) [m/s, world]
        feed-forward; a drone not flying ignores its setpoint."""

    def forward_poses(self, idx: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        """Fresh mocap poses of drones ``idx`` (k,): positions (k, 3) [m, world], orientations (k, 4)
        [quaternion x, y, z, w], for the drones' own estimators."""

    def set_reason(self, i: int, reason: str) -> None:
        """Record why drone ``i`` is doing what it does (a safety event), for its status."""

    def airborne(self) -> np.ndarray:
        """(N,) bool: in the air under control (taking off, flying or landing)."""

    def step(self, dt: float) -> None:
        """Advance by ``dt`` [s]: a simulator integrates, a radio backend flushes and polls its links."""

    def snapshot(self, i: int) -> DroneSnapshot: ...

    def states(self) -> list[tuple[str, str]]:
        """Every drone's (state, reason) as in its snapshot, in order: what the bridge watches each tick for a
        change (a whole snapshot per drone per tick is more than it needs)."""

    def close(self) -> None: ...


@runtime_checkable
class HasTruth(Protocol):
    """A backend that simulates its drones: it knows where they really are (the bridge publishes it)."""

    def truth(self) -> Truth: ...


@runtime_checkable
class HasEstimates(Protocol):
    """A backend whose drones say where their own estimator puts them (real ones, from their firmware)."""

    def estimates(self) -> list[tuple[int, np.ndarray]]:
        """Each drone index with an estimate [m, world] new since the last call."""


@runtime_checkable
class HasReadiness(Protocol):
    """A backend whose drones may not be ready to fly at once (real ones: connected, mocap live)."""

    def not_ready(self) -> list[str]:
        """What still keeps the drones from flying; empty once ready (the bridge declares itself ready then)."""


@dataclass(frozen=True)
class BackendOptions:
    """What the radio bridge's flags say about its drones: the simulated model (``sim``); the fleet file and
    whether to fly above a Crazyradio's packet budget (``cflib``)."""

    model: str = "point"
    crazyflies: str | None = None
    force: bool = False
    dongle: str | None = None
    """Fly only the fleet's drones on this Crazyradio (``radio://N``): one bridge per dongle (``cflib``)."""


BackendFactory = Callable[[Scenario, BackendOptions], DroneBackend]
"""Builds a backend for a scenario's drones from the bridge's options (``registry.BACKENDS`` lists them)."""
