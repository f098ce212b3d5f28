"""Impedance followers for a group of drones. Pure: no Zenoh, time from leader stamps, deterministic.

Each drone's setpoint is ``leader + formation slot + x``, where the offset ``x`` obeys, per axis,
``m*ddx + d*(dx - de) + k*(x - e) = 0``, i.e. the link of the paper's eq. 1 with the external
force ``F = k*e + d*de`` pulling the offset toward an equilibrium ``e``:

* **leader link** (the default): ``e = -(trail_gain / k) * v_leader``. The force is then the
  SwarmTouch-style ``F ~ -trail_gain * v_leader``: the drones trail the leader softly, by
  ``trail_gain / k`` seconds times its velocity (4.0 / 20.88 = 0.19 s, 7.7 cm at 0.4 m/s).
* **obstacle link**: when the drone's nominal point (leader + slot) comes within an obstacle's
  ``r_imp``, the drone breaks its leader link and links to that obstacle: ``e`` becomes the
  deflection ``k_impF * r_imp`` pushing it out of the obstacle (eq. 2), with ``k_impF`` chosen
  so that the equilibrium lies on the ``r_imp`` circle, on the side the drone is on. The ``d*de``
  term lets the offset follow a moving equilibrium without lag. Once the nominal point is out
  of every ``r_imp`` the drone reconnects to the leader.

``e`` is continuous across link changes and its rate is capped, and each setpoint differs from
the previous one by at most ``max_speed * dt``: setpoints never jump.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.follower.impedance import ImpedanceLink
from shared.scenario import Scenario


@dataclass(frozen=True)
class FollowerOutput:
    """One step's result for every drone in the group (row i = drone i).

    setpoint, velocity: (N, 3) [m, m/s, world]; offset: impedance offset (N, 3) [m, world];
    link: obstacle index per drone, -1 for the leader link.
    """

    setpoint: np.ndarray
    velocity: np.ndarray
    offset: np.ndarray
    link: np.ndarray


class FollowerGroup:
    """Followers for ``drone_ids`` (a subset of the scenario's drones, any order)."""

    def __init__(self, scenario: Scenario, drone_ids: list[str]) -> None:
        index = {d: i for i, d in enumerate(scenario.drone_ids)}
        unknown = [d for d in drone_ids if d not in index]
        if unknown:
            raise ValueError(f"drones {', '.join(unknown)} are not in scenario {scenario.name!r}")
        self.ids = list(drone_ids)
        self.slots = scenario.slot_offsets()[[index[d] for d in drone_ids]]
        imp = scenario.impedance
        self.link = ImpedanceLink(imp.mass, imp.damping, imp.stiffness)
        self.trail_gain = scenario.follower.trail_gain
        self.max_speed = scenario.follower.max_speed
        self.centers, _, _, self.r_imp = scenario.obstacle_array()
        self.altitude = scenario.altitude
        n = len(drone_ids)
        self.x = np.zeros((n, 3))
        self.v = np.zeros((n, 3))
        self.equilibrium = np.zeros((n, 3))
        self.setpoint: np.ndarray | None = None
        self.links = np.full(n, -1)
        self.sides = np.ones(n)
        course = np.array(scenario.goal) - np.array(scenario.start)
        self.heading = course / max(float(np.hypot(*course)), 1e-9)
        self.last_stamp_ns: int | None = None

    def _deflection(self, nominal: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Obstacle-link equilibria (N, 3) [m]; updates ``self.links`` and ``self.sides``.

        Coordinates relative to an obstacle: ``a`` along the leader's heading, ``b`` across it.
        A drone whose nominal point enters an ``r_imp`` circle links to that obstacle and keeps
        the side (sign of ``b``) it entered on. Its equilibrium is the circle's point at the same
        ``a`` on that side: the drone is deflected around the pole, never through it, even when
        its nominal point crosses the pole's centre. It reconnects to the leader once its nominal
        point is out of the circle on its own side, or past the pole (``|a| >= r_imp``).
        """
        n = len(nominal)
        deflection = np.zeros((n, 3))
        if not len(self.centers):
            return deflection
        normal = np.array([-heading[1], heading[0]])
        rel = nominal[:, None, :2] - self.centers[None, :, :]                  # (N, M, 2)
        dist = np.linalg.norm(rel, axis=2)
        free = self.links < 0
        depth = np.where(free[:, None], self.r_imp[None, :] - dist, -np.inf)
        entering = free & (depth > 0).any(axis=1)
        if entering.any():
            obstacle = depth[entering].argmax(axis=1)
            self.links[entering] = obstacle
            b = rel[entering, obstacle] @ normal
            self.sides[entering] = np.where(b >= 0, 1.0, -1.0)
        linked = np.flatnonzero(self.links >= 0)
        if not len(linked):
            return deflection
        obstacle = self.links[linked]
        r = self.r_imp[obstacle]
        w = rel[linked, obstacle]
        a, b = w @ heading, w @ normal
        side = self.sides[linked]
        inside = np.hypot(a, b) < r
        crossing = (np.abs(a) < r) & (np.sign(b) != side)
        keep = inside | crossing
        self.links[linked[~keep]] = -1
        linked, obstacle, r, a, b, side = (v[keep] for v in (linked, obstacle, r, a, b, side))
        across = side * np.sqrt(np.maximum(r**2 - a**2, 0.0)) - b
        deflection[linked, :2] = across[:, None] * normal[None, :]
        return deflection

    def update(self, stamp_ns: int, leader_position: np.ndarray, leader_velocity: np.ndarray) -> FollowerOutput | None:
        """Advance to the leader tick stamped ``stamp_ns``; None for a stale or repeated stamp."""
        nominal = leader_position[None, :] + self.slots
        nominal[:, 2] = leader_position[2]
        if self.last_stamp_ns is None:
            self.last_stamp_ns = stamp_ns
            self.setpoint = nominal.copy()
            return FollowerOutput(self.setpoint.copy(), np.zeros_like(nominal), self.x.copy(), self.links.copy())
        dt = (stamp_ns - self.last_stamp_ns) / 1e9
        if dt <= 0:
            return None
        self.last_stamp_ns = stamp_ns

        speed = float(np.hypot(*leader_velocity[:2]))
        if speed > 1e-6:
            self.heading = leader_velocity[:2] / speed
        deflection = self._deflection(nominal, self.heading)
        trail = -(self.trail_gain / self.link.stiffness) * leader_velocity[None, :]
        equilibrium = np.where((self.links >= 0)[:, None], deflection, trail)
        rate = (equilibrium - self.equilibrium) / dt
        rate = _cap_norm(rate, self.max_speed)
        self.equilibrium = self.equilibrium + rate * dt
        force = self.link.stiffness * self.equilibrium + self.link.damping * rate
        self.x, self.v = self.link.step(self.x, self.v, force, dt)

        desired = nominal + self.x
        assert self.setpoint is not None
        step = _cap_norm(desired - self.setpoint, self.max_speed * dt)
        previous = self.setpoint
        self.setpoint = previous + step
        return FollowerOutput(self.setpoint.copy(), step / dt, self.x.copy(), self.links.copy())


def _cap_norm(vectors: np.ndarray, limit: float) -> np.ndarray:
    """Scale each row of ``vectors`` down to Euclidean norm at most ``limit``."""
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors * np.minimum(1.0, limit / np.maximum(norm, 1e-12))
