"""Artificial Potential Field virtual leaders. Pure: no Zenoh, time passed in, deterministic.

:class:`ApfBatch` steps R independent leaders at once (NumPy over runs); :class:`ApfLeader` is
one of them with the interface the planner node uses. Per leader, in the horizontal plane at
flight altitude: attraction ``k_att * (goal - p)`` plus a repulsion from each pole within ``r_apf``
of its centre (``d_o`` its distance, ``d_g`` the distance to the goal), by one of two laws:

* ``paper`` (the paper's eq. 3-4): ``k_rep * (1/d_o - 1/r_apf)`` away from the pole;
* ``goal_scaled`` (Ge and Cui, 2000, with n = 2; the law the authors' code uses): the gradient
  repulsion ``k_rep * (1/d_o - 1/r_apf) * d_g^2 / d_o^2`` away from the pole plus
  ``k_rep * (1/d_o - 1/r_apf)^2 * d_g`` toward the goal. It grows without bound at the pole, so it
  holds a point off a pole however far the goal is, and vanishes at the goal, so a goal next to a
  pole stays reachable.

**Global guide** (beyond the paper, ``guide.py``): poles close enough that no drone passes between them
are a wall; when the straight way to the goal crosses one, the attraction points (with the same
magnitude) at a point ahead on a shortest path that keeps the formation clear of the walls, so walls,
pockets and U shapes are gone round and doors gone through. Single poles are left to the APF.

The leader moves at ``speed`` along the unit total force. Within ``goal_threshold`` of the goal it
counts as arrived and glides straight onto the goal point, so the formation ends on its goal slots.

**Local-minimum escape** (beyond the paper, which reports "oscillatory motion caused by APF local
minima"): every ``STALL_WINDOW_S`` the leader checks how much closer to the goal it got. Less than
``STALL_PROGRESS`` of what its speed allows means it is stuck (stalled or oscillating); it then adds,
for ``ESCAPE_S``, a tangential field around every pole within ``r_apf`` (as strong as the
attraction, turning the side that leads toward the goal), which walks it around the blockage.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from services.planner.guide import Guide
from shared.messages import LEADER_PHASES, LeaderPhase
from shared.numeric import row_norm
from shared.obstacles import ObstacleField
from shared.scenario import PlannerParams, Scenario

IDLE, RUNNING, PAUSED, REACHED = (LEADER_PHASES.index(p) for p in (LeaderPhase.IDLE, LeaderPhase.RUNNING,
                                                                   LeaderPhase.PAUSED, LeaderPhase.REACHED))
STALL_WINDOW_S = 1.0
STALL_PROGRESS = 0.25
ESCAPE_S = 3.0
PATH_REUSE_TOLERANCE_M = 0.1
"""The leader's path preview is reused (the part still ahead) while the leader is within this of it and no
pole has moved by more than this since it was planned; otherwise it is planned afresh."""


@dataclass(frozen=True)
class LeaderTick:
    """One leader after a step: position, velocity (3,) [m, m/s, world], phase, progress [0..1]."""

    position: np.ndarray
    velocity: np.ndarray
    phase: str
    progress: float


class ApfBatch:
    """R APF leaders: start/goal (R, 2) [m], their obstacles, per-leader parameters and altitude [m]."""

    def __init__(self, starts: np.ndarray, goals: np.ndarray, field: ObstacleField,
                 params: list[PlannerParams], altitude: np.ndarray, escape: bool = True,
                 guides: list[Guide | None] | None = None) -> None:
        """``guides``: per run, the walls to go round (None: the plain APF, as the paper's)."""
        self.position = np.array(starts, dtype=float).reshape(-1, 2)
        self.goal = np.array(goals, dtype=float).reshape(-1, 2)
        r = len(self.position)
        self.field = field
        self.k_att = np.array([p.k_att for p in params])
        self.k_rep = np.array([p.k_rep for p in params])
        self.goal_scaled = np.array([p.repulsion == "goal_scaled" for p in params], dtype=bool)
        self.params = list(params)
        self.speed = np.array([p.speed for p in params])
        self.threshold = np.array([p.goal_threshold for p in params])
        self.altitude = np.broadcast_to(np.asarray(altitude, dtype=float), (r,)).copy()
        self.total_distance = row_norm(self.goal - self.position)
        self.phase = np.full(r, IDLE)
        self.escape = escape
        self.escape_left_s = np.zeros(r)
        self.escape_sign = np.ones(r)
        self.escapes = np.zeros(r, dtype=int)
        self._window_s = np.zeros(r)
        self._window_distance = self.total_distance.copy()
        self.guides = list(guides) if guides is not None else [None] * r
        self._guided = [i for i, g in enumerate(self.guides) if g is not None and g.has_walls]

    def __len__(self) -> int:
        return len(self.position)

    def command(self, name: str, runs: np.ndarray | None = None) -> None:
        """Apply ``start`` or ``pause`` to the given runs (all if None); others do not concern leaders."""
        idx = np.arange(len(self)) if runs is None else np.asarray(runs)
        if name == "start":
            idx = idx[(self.phase[idx] == IDLE) | (self.phase[idx] == PAUSED)]
            self.phase[idx] = RUNNING
        elif name == "pause":
            idx = idx[self.phase[idx] == RUNNING]
            self.phase[idx] = PAUSED

    def _repulsion(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Repulsion (R, 2), unit vectors away from each pole (R, M, 2) and which poles act (R, M)."""
        away = p[:, None, :] - self.field.centers
        dist = np.maximum(row_norm(away), 1e-6)
        unit = away / dist[..., None]
        inside = dist <= self.field.r_apf
        closeness = np.where(inside, 1.0 / dist - 1.0 / np.maximum(self.field.r_apf, 1e-9), 0.0)  # (R, M) [1/m]
        k_rep = self.k_rep[:, None]
        repulsion = (unit * (k_rep * closeness)[..., None]).sum(axis=1)
        if self.goal_scaled.any():
            to_goal = self.goal - p
            d_goal = row_norm(to_goal)
            goal_unit = to_goal / np.maximum(d_goal, 1e-12)[:, None]
            away_part = (unit * (k_rep * closeness * d_goal[:, None] ** 2 / dist**2)[..., None]).sum(axis=1)
            goal_part = goal_unit * (k_rep * closeness**2).sum(axis=1, keepdims=True) * d_goal[:, None]
            repulsion = np.where(self.goal_scaled[:, None], away_part + goal_part, repulsion)
        return repulsion, unit, inside

    def force(self, p: np.ndarray) -> np.ndarray:
        """The plain APF force at ``p`` (R, 2): attraction plus repulsion (no escape field)."""
        return self.k_att[:, None] * (self.goal - p) + self._repulsion(p)[0]

    def direction(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction to move from ``p`` (R, 2) and the distance left to the goal (R,) [m]."""
        to_goal = self.goal - p
        d_goal = row_norm(to_goal)
        attraction = self.k_att[:, None] * self._heading(p, to_goal)
        repulsion, unit, inside = self._repulsion(p)
        force = attraction + repulsion
        escaping = (self.escape_left_s > 0)[:, None, None] & inside[..., None]
        if escaping.any():
            tangent = np.stack([-unit[..., 1], unit[..., 0]], axis=-1) * self.escape_sign[:, None, None]
            strength = row_norm(attraction)[:, None, None]
            force = force + np.where(escaping, tangent * strength, 0.0).sum(axis=1)
        near = d_goal <= self.threshold
        force = np.where(near[:, None], to_goal, force)
        norm = row_norm(force)[:, None]
        return np.where(norm > 1e-12, force / np.maximum(norm, 1e-12), 0.0), d_goal

    def _heading(self, p: np.ndarray, to_goal: np.ndarray) -> np.ndarray:
        """What the attraction pulls along (R, 2): toward the goal, or, where a wall stands in the way, toward
        the guide's point ahead, as far as the goal is (the balance with the repulsion stays the paper's)."""
        if not self._guided:
            return to_goal
        heading = to_goal.copy()
        for i in self._guided:
            guide = self.guides[i]
            if not guide.blocked(p[i], self.goal[i]):
                continue
            if not guide.planned:
                guide.plan(p[i], self.goal[i])
            carrot = guide.carrot(p[i])
            if carrot is None:
                continue  # walled in: the APF (and its escape) is all there is
            toward = carrot - p[i]
            heading[i] = toward * (np.hypot(*to_goal[i]) / max(float(np.hypot(*toward)), 1e-9))
        return heading

    def move_obstacle(self, run: int, name: str, center: tuple[float, float]) -> bool:
        """Move pole ``name`` of ``run``; its walls are rebuilt and its path replanned when next needed."""
        if not self.field.move(run, name, center):
            return False
        guide = self.guides[run]
        if guide is not None:
            guide.set_poles(self.field.centers[run], self.field.radius[run], self.field.r_imp[run])
            self._guided = [i for i, g in enumerate(self.guides) if g is not None and g.has_walls]
        return True

    def _watch_for_stall(self, dt: float, running: np.ndarray, d_goal: np.ndarray) -> None:
        self.escape_left_s = np.maximum(self.escape_left_s - dt, 0.0)
        self._window_s[running] += dt
        due = running & (self._window_s >= STALL_WINDOW_S)
        if not due.any():
            return
        progress = self._window_distance - d_goal
        stuck = due & (progress < STALL_PROGRESS * self.speed * self._window_s) & (self.escape_left_s <= 0)
        if stuck.any():
            # turn the way that leads round the nearest pole toward the goal
            away = self.position[:, None, :] - self.field.centers
            nearest = row_norm(away).argmin(axis=1) if self.field.centers.shape[1] else None
            if nearest is not None:
                a = away[np.arange(len(self)), nearest]
                g = self.goal - self.position
                cross = a[:, 0] * g[:, 1] - a[:, 1] * g[:, 0]
                sign = np.where(cross >= 0, 1.0, -1.0)
                self.escape_sign = np.where(stuck, sign, self.escape_sign)
            self.escape_left_s[stuck] = ESCAPE_S
            self.escapes[stuck] += 1
        self._window_distance = np.where(due, d_goal, self._window_distance)
        self._window_s[due] = 0.0

    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance running leaders by ``dt`` [s]; positions and velocities (R, 3) [m, m/s, world]."""
        velocity = np.zeros_like(self.position)
        running = self.phase == RUNNING
        if dt > 0 and running.any():
            direction, d_goal = self.direction(self.position)
            near = d_goal <= self.threshold
            advance = np.where(near, np.minimum(self.speed * dt, d_goal), self.speed * dt)
            move = np.where(running[:, None], direction * advance[:, None], 0.0)
            self.position = self.position + move
            velocity = move / dt
            remaining = row_norm(self.goal - self.position)
            arrived = running & (remaining < 1e-9)
            self.position[arrived] = self.goal[arrived]
            self.phase[arrived] = REACHED
            if self.escape:
                self._watch_for_stall(dt, running & ~arrived, remaining)
        return self.positions3(), np.column_stack([velocity, np.zeros(len(self))])

    def preview(self, run: int, step_m: float = 0.05, max_points: int = 400) -> np.ndarray:
        """The path leader ``run``'s field would take from where it is now, (K, 3) [m, world]."""
        one = slice(run, run + 1)
        field = ObstacleField(self.field.centers[one], self.field.radius[one], self.field.r_apf[one],
                              self.field.r_imp[one], self.field.names[one])
        params = self.params[run]
        guide = copy.deepcopy(self.guides[run])
        probe = ApfBatch(self.position[one].copy(), self.goal[one], field, [params], self.altitude[one], self.escape,
                         [guide])
        probe.command("start")
        dt = step_m / float(self.speed[run])
        points = [probe.positions3()[0]]
        while len(points) < max_points and probe.phase[0] == RUNNING:
            points.append(probe.step(dt)[0][0])
        return np.array(points)

    def positions3(self) -> np.ndarray:
        return np.column_stack([self.position, self.altitude])

    def progress(self) -> np.ndarray:
        remaining = row_norm(self.goal - self.position)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(self.total_distance > 0, 1 - remaining / self.total_distance, 1.0)
        return np.clip(frac, 0.0, 1.0)


def scenario_guide(scenario: Scenario) -> Guide:
    """The walls of ``scenario``'s poles, for a leader kept inside its arena."""
    obstacles = scenario.obstacles
    centers = np.array([o.center for o in obstacles], dtype=float).reshape(-1, 2)
    bounds = (scenario.arena.min[0], scenario.arena.min[1], scenario.arena.max[0], scenario.arena.max[1])
    return Guide(centers, np.array([o.radius for o in obstacles]), np.array([o.r_imp for o in obstacles]),
                 scenario.formation.radius, bounds)


@dataclass
class _PlannedPath:
    """A preview as planned: its points (K, 3) [m, world], the poles' centres then (M, 2) [m], what it was
    asked for, and the index of the point the leader was last nearest."""

    points: np.ndarray
    centers: np.ndarray
    request: tuple[float, int]
    passed: int = 0


class ApfLeader:
    """One virtual leader for one scenario (what the planner node runs)."""

    def __init__(self, scenario: Scenario, escape: bool = True) -> None:
        self.scenario = scenario
        self.batch = ApfBatch(np.array([scenario.start]), np.array([scenario.goal]),
                              ObstacleField.from_runs([scenario.obstacles]), [scenario.planner],
                              np.array([scenario.altitude]), escape, [scenario_guide(scenario)])
        self._planned: _PlannedPath | None = None
        self.plans = 0
        """How many previews were planned afresh (the others reused the part still ahead)."""

    @property
    def phase(self) -> str:
        return LEADER_PHASES[self.batch.phase[0]]

    @property
    def position(self) -> np.ndarray:
        return self.batch.position[0]

    def command(self, name: str) -> None:
        self.batch.command(name)

    def move_obstacle(self, name: str, center: tuple[float, float]) -> bool:
        """Follow a moving pole; False if the scenario has no pole of that name."""
        return self.batch.move_obstacle(0, name, center)

    def step(self, dt: float) -> LeaderTick:
        """Advance by ``dt`` [s] (a no-op unless running) and return the new state."""
        positions, velocities = self.batch.step(dt)
        return LeaderTick(positions[0], velocities[0], self.phase, float(self.batch.progress()[0]))

    def preview(self, step_m: float = 0.05, max_points: int = 400) -> np.ndarray:
        """The path the field would take from the current position, (K, 3) [m, world]: the current position,
        then the part still ahead of the last planned path while the leader keeps to it (within
        ``PATH_REUSE_TOLERANCE_M``, no pole moved more than that, enough of it left); else planned afresh
        (a plan steps a probe leader some hundred times: a fifth of the planner's CPU when made every second)."""
        kept = self._planned
        if kept is not None and kept.request == (step_m, max_points):
            moved = row_norm(self.batch.field.centers[0] - kept.centers)
            if not moved.size or moved.max() <= PATH_REUSE_TOLERANCE_M:
                ahead = row_norm(kept.points[kept.passed:, :2] - self.position)
                nearest = kept.passed + int(ahead.argmin())
                left = len(kept.points) - nearest - 1
                truncated = len(kept.points) >= max_points
                if ahead.min() <= PATH_REUSE_TOLERANCE_M and (not truncated or left >= max_points // 2):
                    kept.passed = nearest
                    return np.vstack([self.batch.positions3()[0], kept.points[nearest + 1:]])
        points = self.batch.preview(0, step_m, max_points)
        self._planned = _PlannedPath(points, self.batch.field.centers[0].copy(), (step_m, max_points))
        self.plans += 1
        return points
