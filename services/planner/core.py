"""Artificial Potential Field virtual leader. Pure: no Zenoh, time passed in, deterministic.

The leader moves in the horizontal plane at flight altitude. Forces (the paper's eq. 3-4):
attraction ``k_att * (goal - p)``; repulsion from each obstacle within ``r_apf`` of its centre,
of magnitude ``k_rep * (1/d_o - 1/r_apf)`` pointing away from it. The leader moves at ``speed``
along the unit total force. Within ``goal_threshold`` of the goal it counts as arrived and glides
straight onto the goal point, so the formation ends on its goal slots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.scenario import PlannerParams, Scenario

PHASES = ("idle", "running", "paused", "reached")


def apf_force(p: np.ndarray, goal: np.ndarray, centers: np.ndarray, r_apf: np.ndarray,
              k_att: float, k_rep: float) -> np.ndarray:
    """Total APF force at horizontal position ``p`` (2,) [m, world]; returns (2,)."""
    force = k_att * (goal - p)
    if len(centers):
        away = p - centers
        dist = np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-6)
        inside = dist <= r_apf
        if inside.any():
            mag = k_rep * (1.0 / dist[inside] - 1.0 / r_apf[inside])
            force = force + (away[inside] / dist[inside, None] * mag[:, None]).sum(axis=0)
    return force


@dataclass(frozen=True)
class LeaderTick:
    """Leader after one step: position, velocity [m, m/s, world], phase, progress [0..1]."""

    position: np.ndarray
    velocity: np.ndarray
    phase: str
    progress: float


class ApfLeader:
    """The virtual leader's state machine: idle -> running <-> paused -> reached."""

    def __init__(self, scenario: Scenario) -> None:
        self.params: PlannerParams = scenario.planner
        self.altitude = scenario.altitude
        self.goal = np.array(scenario.goal, dtype=float)
        self.position = np.array(scenario.start, dtype=float)
        centers, _, r_apf, _ = scenario.obstacle_array()
        self.centers, self.r_apf = centers, r_apf
        self.total_distance = float(np.linalg.norm(self.goal - self.position))
        self.phase = "idle"

    def command(self, name: str) -> None:
        """Apply a mission command (start, pause); others do not concern the leader."""
        if name == "start" and self.phase in ("idle", "paused"):
            self.phase = "running"
        elif name == "pause" and self.phase == "running":
            self.phase = "paused"

    def _direction(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """Unit direction to move from ``p`` and the distance left to the goal [m]."""
        to_goal = self.goal - p
        d_goal = float(np.hypot(*to_goal))
        if d_goal <= self.params.goal_threshold:
            return (to_goal / d_goal if d_goal > 0 else to_goal), d_goal
        force = apf_force(p, self.goal, self.centers, self.r_apf, self.params.k_att, self.params.k_rep)
        norm = float(np.hypot(*force))
        return (force / norm if norm > 1e-12 else np.zeros(2)), d_goal

    def step(self, dt: float) -> LeaderTick:
        """Advance by ``dt`` [s] (ignored unless running) and return the new state."""
        velocity = np.zeros(2)
        if self.phase == "running" and dt > 0:
            direction, d_goal = self._direction(self.position)
            advance = min(self.params.speed * dt, d_goal) if d_goal <= self.params.goal_threshold \
                else self.params.speed * dt
            new_position = self.position + direction * advance
            velocity = (new_position - self.position) / dt
            self.position = new_position
            if np.hypot(*(self.goal - self.position)) < 1e-9:
                self.position = self.goal.copy()
                self.phase = "reached"
        return self.tick(velocity)

    def tick(self, velocity_xy: np.ndarray | None = None) -> LeaderTick:
        """The current state as a :class:`LeaderTick` (3-D, at flight altitude)."""
        v = np.zeros(2) if velocity_xy is None else velocity_xy
        remaining = float(np.hypot(*(self.goal - self.position)))
        progress = 1.0 if self.total_distance == 0 else max(0.0, min(1.0, 1 - remaining / self.total_distance))
        return LeaderTick(np.array([*self.position, self.altitude]), np.array([*v, 0.0]), self.phase, progress)

    def preview(self, step_m: float = 0.05, max_points: int = 400) -> np.ndarray:
        """The path the field would take from the current position, (K, 3) [m, world]."""
        p = self.position.copy()
        points = [p.copy()]
        for _ in range(max_points - 1):
            direction, d_goal = self._direction(p)
            if d_goal < 1e-9 or not direction.any():
                break
            p = p + direction * min(step_m, d_goal) if d_goal <= self.params.goal_threshold \
                else p + direction * step_m
            points.append(p.copy())
        path = np.array(points)
        return np.column_stack([path, np.full(len(path), self.altitude)])
