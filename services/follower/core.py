"""Impedance followers. Pure: no Zenoh, dt passed in (from leader stamps), deterministic.

:class:`FollowerBatch` steps R runs of N drones at once; :class:`FollowerGroup` is the part of
one run a follower process serves, fed by leader ticks and their stamps.

Each drone's setpoint is ``leader + formation slot + x``, where the offset ``x`` obeys, per axis,
``m*ddx + d*(dx - de) + k*(x - e) = 0``, i.e. the link of the paper's eq. 1 with the external
force ``F = k*e + d*de`` pulling the offset toward an equilibrium ``e``:

* **leader link** (the default): ``e = -(trail_gain / k) * v_leader``. The force is then the
  SwarmTouch-style ``F ~ -trail_gain * v_leader``: the drones trail the leader softly, by
  ``trail_gain / k`` seconds times its velocity (4.0 / 20.88 = 0.19 s, 7.7 cm at 0.4 m/s).
* **obstacle link**: when the drone's nominal point (leader + slot) comes within a pole's ``r_imp``,
  the drone breaks its leader link and links to that pole: ``e`` becomes the deflection that puts
  the drone on a circle of radius ``k_impF * r_imp`` round the pole (eq. 2), on the side it is on, or on
  the leader's side if it heads straight at the pole (so the swarm closes up rather than spreads), with
  ``k_impF = 1 + deflection_lead_s * v_avg / r_imp`` growing with the drone's average speed ``v_avg``
  as the paper prescribes. The ``d*de`` term lets the offset follow the moving
  equilibrium without lag. The drone reconnects once its nominal point is clear.

``e`` changes at a capped rate; drones of a group keep between ``min_separation`` and
``max_spread`` from each other (and from drones other processes serve, given their poses).

**Flyable setpoints** (:mod:`services.follower.flyable`): the setpoint moves toward that desired point at
most ``max_speed``, its velocity changes by at most ``max_accel * dt``, and it brakes at ``brake_accel``
in time to stop before any pole's keep-out and before ``min_separation`` from (or ``max_spread`` to)
another drone: setpoints never jump, and a quadrotor can follow them.

**Last filter** (after deflection, spacing and the step cap, live and offline alike): a setpoint never
enters any pole's keep-out (pole radius + ``DRONE_RADIUS_M``, the contact distance) nor comes closer than
``min_separation`` to another drone while approaching it. A step that would slides along the pole it
meets; if it still would, the drone waits where it is (slows to a stop) rather than pass through. Of two
drones of the group whose steps together would close their pair, the one behind (along the leader's heading)
waits and the one ahead goes on, so a queue packed round a pole unwinds from its head.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.follower.flyable import (
    Neighbours,
    brake_for_drones,
    brake_for_poles,
    neighbours,
    poles_around,
    toward,
    within_reach,
)
from services.follower.impedance import ImpedanceLink
from shared.freshness import OrderedStream
from shared.numeric import cap_norm, row_norm
from shared.obstacles import ObstacleField
from shared.scenario import DRONE_RADIUS_M, FollowerParams, ImpedanceParams, Scenario
from shared.units import NS_PER_S

SPEED_AVERAGE_TAU_S = 1.0
SIDE_KEEP_FRACTION = 0.5
BRAKE_PASSES = 3
"""Alternations of the drone and pole braking: each can undo a little of the other, three settle them."""
CLOSING_TOLERANCE_M = 1e-4
"""The last filter's closing test ignores a step closing a pair by less than this [m, per tick]: what three
braking passes leave over, which would otherwise hold two drones beside a pole waiting for each other."""

YIELD_PASSES = 3
"""Passes of the last filter in which only the drone behind, of a pair closing under ``min_separation``, waits
(each pass can make another pair close: a drone that stops may be closed on from behind); then both wait."""

STEP_RESOLUTION_NS = 10_000
"""A live follower's step (the difference of two leader stamps) is rounded to this [ns, 10 us]: the impedance
link's exact discretisation (a matrix exponential) is then reused across ticks whose stamps jitter by
microseconds (a few hundred distinct steps a flight instead of one per tick); the rounding, at most 5 us, is
0.05% of a 100 Hz tick and moves a flight by under 0.1 mm (tests/test_follower_core.py holds it there).
Offline steps (whole ticks) are multiples of it and unchanged."""


CATCH_UP_AFTER_S = 0.1
"""Waiting leader ticks spanning more than this [s] mean the follower fell behind: it answers the newest only.
Within it (a tick or two of scheduling jitter) every tick is answered in turn, deterministically."""


def fell_behind(stamps_ns: list[int]) -> bool:
    """Whether leader ticks waiting together, stamped ``stamps_ns`` [ns], span more than ``CATCH_UP_AFTER_S``:
    the process was starved or stopped, and answering each in turn would keep every setpoint that far behind
    the leader until the backlog is stale."""
    return len(stamps_ns) >= 2 and max(stamps_ns) - min(stamps_ns) > CATCH_UP_AFTER_S * NS_PER_S


def rounded_step_s(dt: float) -> float:
    """``dt`` [s] to the nearest ``STEP_RESOLUTION_NS``, or ``dt`` itself if that would be no step at all."""
    steps = round(dt * NS_PER_S / STEP_RESOLUTION_NS)
    return steps * STEP_RESOLUTION_NS / NS_PER_S if steps > 0 else dt


@dataclass(frozen=True)
class FollowerOutput:
    """One step for every drone (leading axes (R, N) in a batch, (N,) in a group).

    setpoint, velocity: [m, m/s, world]; offset: impedance offset [m, world];
    link: index of the linked obstacle, -1 for the leader link.
    """

    setpoint: np.ndarray
    velocity: np.ndarray
    offset: np.ndarray
    link: np.ndarray


class FollowerBatch:
    """R runs x N drones: slots (R, N, 3) [m], obstacles per run, parameters per run."""

    def __init__(self, slots: np.ndarray, field: ObstacleField, impedance: list[ImpedanceParams],
                 follower: list[FollowerParams], headings: np.ndarray) -> None:
        self.slots = np.asarray(slots, dtype=float)
        r, n, _ = self.slots.shape
        self.field = field
        self.link = ImpedanceLink(np.array([p.mass for p in impedance]), np.array([p.damping for p in impedance]),
                                  np.array([p.stiffness for p in impedance]))
        col = lambda name: np.array([getattr(p, name) for p in follower])[:, None]  # noqa: E731
        self.trail_gain, self.max_speed = col("trail_gain"), col("max_speed")
        self.min_separation, self.max_spread = col("min_separation"), col("max_spread")
        self.deflection_lead_s = col("deflection_lead_s")
        self.max_accel, self.brake_accel = col("max_accel"), col("brake_accel")
        self.heading = np.asarray(headings, dtype=float).reshape(r, 2)
        self.x = np.zeros((r, n, 3))
        self.v = np.zeros((r, n, 3))
        self.equilibrium = np.zeros((r, n, 3))
        self.setpoint: np.ndarray | None = None
        self.velocity = np.zeros((r, n, 3))
        self._desired: np.ndarray | None = None
        self.avg_speed = np.zeros((r, n))
        self.links = np.full((r, n), -1)
        self.sides = np.ones((r, n))

    def nominal(self, leader_position: np.ndarray) -> np.ndarray:
        """Leader + slot (R, N, 3) [m, world], at the leader's height."""
        nominal = leader_position[:, None, :] + self.slots
        nominal[..., 2] = leader_position[:, None, 2]
        return nominal

    def start(self, leader_position: np.ndarray) -> FollowerOutput:
        """First tick: every drone on its slot, at rest."""
        self.setpoint = self.nominal(leader_position)
        return FollowerOutput(self.setpoint.copy(), np.zeros_like(self.setpoint), self.x.copy(), self.links.copy())

    def _deflection(self, nominal: np.ndarray) -> np.ndarray:
        """Obstacle-link equilibria (R, N, 3) [m]; updates ``links`` and ``sides``.

        Coordinates relative to a pole: ``a`` along the leader's heading, ``b`` across it. A drone
        whose nominal point enters an ``r_imp`` circle links to that pole and keeps the side (sign of
        ``b``) it entered on. Its equilibrium is the point at the same ``a`` on the deflection circle
        (radius ``k_impF * r_imp``) on that side: it is deflected round the pole, never through it,
        even when its nominal point crosses the pole's centre. It reconnects to the leader once its
        nominal point is out of the deflection circle on its own side, or past the pole.
        """
        deflection = np.zeros_like(nominal)
        if not self.field.centers.shape[1]:
            return deflection
        normal = np.stack([-self.heading[:, 1], self.heading[:, 0]], axis=-1)             # (R, 2)
        rel = nominal[:, :, None, :2] - self.field.centers[:, None, :, :]                  # (R, N, M, 2)
        dist = row_norm(rel)                                                # (R, N, M)
        free = self.links < 0
        depth = np.where(free[..., None], self.field.r_imp[:, None, :] - dist, -np.inf)
        entering = free & (depth > 0).any(axis=-1)
        if entering.any():
            obstacle = depth.argmax(axis=-1)
            center = np.take_along_axis(self.field.centers, obstacle[..., None], 1)          # (R, N, 2)
            r_enter = np.take_along_axis(self.field.r_imp, obstacle, 1)
            b_drone = np.einsum("rnk,rk->rn", self.setpoint[..., :2] - center, normal)
            b_leader = np.einsum("rnk,rk->rn", nominal[..., :2] - self.slots[..., :2] - center, normal)
            # a drone well to one side keeps it; one heading at the pole passes on the leader's side,
            # so the swarm closes up instead of spreading out
            side = np.where(np.abs(b_drone) >= SIDE_KEEP_FRACTION * r_enter, b_drone, b_leader)
            self.links = np.where(entering, obstacle, self.links)
            self.sides = np.where(entering, np.where(side >= 0, 1.0, -1.0), self.sides)
        linked = self.links >= 0
        if not linked.any():
            return deflection
        obstacle = np.maximum(self.links, 0)
        w = np.take_along_axis(rel, obstacle[..., None, None], 2)[:, :, 0]                 # (R, N, 2)
        r_imp = np.take_along_axis(self.field.r_imp, obstacle, 1)                          # (R, N)
        radius = r_imp + self.deflection_lead_s * self.avg_speed                           # k_impF * r_imp
        a = np.einsum("rnk,rk->rn", w, self.heading)
        b = np.einsum("rnk,rk->rn", w, normal)
        keep = linked & ((np.hypot(a, b) < radius) | ((np.abs(a) < radius) & (np.sign(b) != self.sides)))
        self.links = np.where(keep, self.links, -1)
        across = np.where(keep, self.sides * np.sqrt(np.maximum(radius**2 - a**2, 0.0)) - b, 0.0)
        deflection[..., :2] = across[..., None] * normal[:, None, :]
        return deflection

    def _keep_spacing(self, desired: np.ndarray, around: Neighbours) -> np.ndarray:
        """Keep every pair of drones between ``min_separation`` and ``max_spread`` [m] apart: a pair in
        the group moves half-way each, a drone another process serves is not moved (ours moves fully).
        Only the drones with a pair that may be out of bounds are computed (:func:`within_reach`)."""
        for _ in range(2):
            moved = False
            for in_group, share in ((True, 0.5), (False, 1.0)):
                lag = row_norm(desired - self.setpoint)                                    # (R, N) [m]
                runs, drones, k = within_reach(around, in_group, lag, self.min_separation, self.max_spread)
                if len(runs) == 0:
                    continue
                partner = desired if in_group else around.partners[k]
                diff = desired[runs, drones][:, None] - partner[runs]                       # (A, K, 3)
                dist = row_norm(diff)
                error = (np.clip(self.min_separation[runs] - dist, 0.0, None)
                         - np.clip(dist - self.max_spread[runs], 0.0, None))                # + push, - pull
                if in_group:
                    error[np.arange(len(runs)), drones] = 0.0  # a drone and itself
                if error.any():
                    unit = diff / np.maximum(dist, 1e-9)[..., None]
                    desired = desired.copy()
                    desired[runs, drones] += share * (unit * error[..., None]).sum(axis=1)
                    moved = True
            if not moved:
                break
        return desired

    def _inside_poles(self, points: np.ndarray) -> np.ndarray:
        """(R, N) whether ``points`` (R, N, 3) lie inside any pole's keep-out, and (R, N) the deepest pole."""
        gap = row_norm(points[:, :, None, :2] - self.field.centers[:, None]) - (self.field.radius[:, None]
                                                                              + DRONE_RADIUS_M)  # (R, N, M)
        if gap.shape[2] == 0:
            return np.zeros(points.shape[:2], bool), np.zeros(points.shape[:2], int)
        return (gap < 0).any(axis=2), gap.argmin(axis=2)

    def _last_filter(self, step: np.ndarray, around: Neighbours) -> np.ndarray:
        """``step`` (R, N, 3) [m] from the current setpoints, made safe (see the module docstring)."""
        here = self.setpoint
        inside, pole = self._inside_poles(here + step)
        if inside.any():
            r_idx, n_idx = np.nonzero(inside)
            centre = self.field.centers[r_idx, pole[r_idx, n_idx]]
            outward = here[r_idx, n_idx, :2] - centre
            outward /= np.maximum(row_norm(outward), 1e-9)[:, None]
            s = step[r_idx, n_idx].copy()
            s[:, :2] -= np.minimum((s[:, :2] * outward).sum(axis=1), 0.0)[:, None] * outward  # slide along it
            step = step.copy()
            step[r_idx, n_idx] = s
            still, _ = self._inside_poles(here + step)
            step[still & inside] = 0.0  # no safe point this tick: wait
        for passes, in_group in ((YIELD_PASSES, True), (0, False)):  # a step closing a pair under min_separation waits
            step = self._wait_for_drones(step, around, in_group, passes)
        return step

    def _closing_pairs(self, step: np.ndarray, around: Neighbours, in_group: bool
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The drones (run and drone indices, (A,)) with a pair that ``step`` closes under ``min_separation``, and
        which pairs (A, K): partners of the group move by their own steps, drones served elsewhere stay."""
        runs, drones, k = within_reach(around, in_group, row_norm(step), self.min_separation)
        if len(runs) == 0:
            return runs, drones, np.zeros((0, 0), bool)
        new = self.setpoint + step
        partner_now = new if in_group else around.partners[k]
        dist_new = row_norm(new[runs, drones][:, None] - partner_now[runs])                  # (A, K)
        dist_old = around.dist[k][runs, drones]
        closing = (dist_new < self.min_separation[runs]) & (dist_new < dist_old - CLOSING_TOLERANCE_M)
        if in_group:
            closing[np.arange(len(runs)), drones] = False
        return runs, drones, closing

    def _wait_for_drones(self, step: np.ndarray, around: Neighbours, in_group: bool, passes: int) -> np.ndarray:
        """``step`` with the drones whose step closes a pair under ``min_separation`` standing still.

        Within the group, for up to ``passes`` passes, only one drone of a closing pair waits: the one behind
        (less far along the leader's heading; the higher index if level) unless its partner already stands, and
        the pairs are checked again. Both waiting would hold a queue of drones packed closer than
        ``min_separation`` (rounding a pole, say) still for good, each waiting for the next; the one ahead
        going on undoes the queue from its head. Then every drone of a pair still closing waits."""
        progress: np.ndarray | None = None  # (R, N) [m] along the heading: worked out once, if a pair closes
        for yield_pass in range(passes + 1):
            runs, drones, closing = self._closing_pairs(step, around, in_group)
            if not closing.any():
                break
            if yield_pass < passes:
                if progress is None:
                    progress = np.einsum("rnk,rk->rn", self.setpoint[..., :2], self.heading)
                mine, theirs = progress[runs, drones][:, None], progress[runs]                 # (A, 1), (A, N)
                index = np.arange(closing.shape[1])
                behind = (mine < theirs) | ((mine == theirs) & (drones[:, None] > index))
                partner_stands = ~row_norm(step[runs]).astype(bool)                            # (A, N)
                waiting = (closing & (behind | partner_stands)).any(axis=1)
            else:
                waiting = closing.any(axis=1)
            step = step.copy()
            step[runs[waiting], drones[waiting]] = 0.0
        return step

    def _flyable_velocity(self, desired: np.ndarray, dt: float, around: Neighbours) -> np.ndarray:
        """Setpoint velocity (R, N, 3) [m/s] toward ``desired`` (R, N, 3) [m] that a quadrotor can fly and that
        brakes in time for poles and drones (see :mod:`services.follower.flyable`)."""
        previous = self.setpoint if self._desired is None else self._desired
        self._desired = desired
        desired_velocity = cap_norm((desired - previous) / dt, self.max_speed[..., None])
        velocity = toward(self.velocity, self.setpoint, desired, desired_velocity, self.max_speed, self.max_accel, dt)
        poles = poles_around(self.setpoint, self.field.centers, self.field.radius, self.brake_accel)
        for _ in range(BRAKE_PASSES):
            before = velocity
            velocity = brake_for_poles(brake_for_drones(velocity, around), poles)
            if velocity is before:  # neither cut anything: the passes left would not either
                break
        return cap_norm(velocity, self.max_speed[..., None])

    def step(self, dt: float, leader_position: np.ndarray, leader_velocity: np.ndarray,
             others: np.ndarray | None = None) -> FollowerOutput:
        """Advance by ``dt`` > 0 [s] given the leaders (R, 3) and other drones' positions (R, K, 3)."""
        assert self.setpoint is not None, "call start() first"
        nominal = self.nominal(leader_position)
        speed = row_norm(leader_velocity[:, :2])
        moving = speed > 1e-6
        self.heading[moving] = leader_velocity[moving, :2] / speed[moving, None]

        deflection = self._deflection(nominal)
        stiffness, damping = self.link.stiffness[:, None, None], self.link.damping[:, None, None]
        trail = -(self.trail_gain[..., None] / stiffness) * leader_velocity[:, None, :]
        equilibrium = np.where((self.links >= 0)[..., None], deflection, trail)
        rate = cap_norm((equilibrium - self.equilibrium) / dt, self.max_speed[..., None])
        self.equilibrium = self.equilibrium + rate * dt
        force = stiffness * self.equilibrium + damping * rate
        self.x, self.v = self.link.step(self.x, self.v, force, dt)

        around = neighbours(self.setpoint, self.min_separation, self.max_spread, self.brake_accel, others)
        desired = self._keep_spacing(nominal + self.x, around)
        velocity = self._last_filter(self._flyable_velocity(desired, dt, around) * dt, around) / dt
        self.setpoint = self.setpoint + velocity * dt
        self.velocity = velocity
        blend = 1.0 - np.exp(-dt / SPEED_AVERAGE_TAU_S)
        self.avg_speed += blend * (row_norm(velocity) - self.avg_speed)
        return FollowerOutput(self.setpoint.copy(), velocity, self.x.copy(), self.links.copy())


def course_heading(scenario: Scenario) -> np.ndarray:
    """Unit vector from start to goal (2,), the heading before the leader first moves."""
    course = np.array(scenario.goal) - np.array(scenario.start)
    return course / max(float(np.hypot(*course)), 1e-9)


class FollowerGroup:
    """Followers for ``drone_ids`` (a subset of one scenario's drones, any order), fed leader ticks."""

    def __init__(self, scenario: Scenario, drone_ids: list[str]) -> None:
        index = {d: i for i, d in enumerate(scenario.drone_ids)}
        unknown = [d for d in drone_ids if d not in index]
        if unknown:
            raise ValueError(f"drones {', '.join(unknown)} are not in scenario {scenario.name!r}")
        self.ids = list(drone_ids)
        slots = scenario.slot_offsets()[[index[d] for d in drone_ids]]
        self.batch = FollowerBatch(slots[None], ObstacleField.from_runs([scenario.obstacles]), [scenario.impedance],
                                   [scenario.follower], course_heading(scenario)[None])
        self.max_speed = scenario.follower.max_speed
        self.stream = OrderedStream()
        self.last_drop: str | None = None
        """Why the last tick was dropped (None if it was used)."""

    @property
    def field(self) -> ObstacleField:
        return self.batch.field

    def update(self, stamp_ns: int, now_ns: int, leader_position: np.ndarray, leader_velocity: np.ndarray,
               others: np.ndarray | None = None, skew_ns: int = 0) -> FollowerOutput | None:
        """Advance to the leader tick stamped ``stamp_ns`` [ns, sender's clock], received at ``now_ns``
        [ns, this clock], the sender's clock ``skew_ns`` behind this one. None (and ``last_drop`` says why) for
        a tick too far from this clock, or not after the last one: see :mod:`shared.freshness`. The step is
        at most ``MAX_STEP_S``. ``others``: positions (K, 3) [m, world] of drones this group must keep clear of."""
        dt, self.last_drop = self.stream.accept(stamp_ns, now_ns, skew_ns)
        if self.last_drop is not None:
            return None
        if dt is not None:
            dt = rounded_step_s(dt)
        leader_position, leader_velocity = leader_position[None], leader_velocity[None]
        if dt is None:
            out = self.batch.start(leader_position)
        else:
            out = self.batch.step(dt, leader_position, leader_velocity, None if others is None else others[None])
        return FollowerOutput(out.setpoint[0], out.velocity[0], out.offset[0], out.link[0])
