"""Offline experiments: the services' own cores and simulated drones, stepped on a virtual clock.

No Zenoh and no wall clock: the same input gives the same output, to the bit. Many runs (a
sweep, a set of forests) step together as one batch, vectorised over runs and drones.

Each run: ``takeoff`` at t = 0; ``start`` once all its drones have hovered for ``HOVER_S``; ``land``
once the goal is reached and the drones have settled on their goal slots (or at the time limit);
done once all have landed.

Methods:

* ``swarmpath``: one APF virtual leader per run, impedance followers, as the services do;
* ``apf``: conventional APF, each drone its own APF point from its slot at the start to its slot at
  the goal, with the same parameters and speed, flown on the same simulated drones.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.follower.core import FollowerBatch, course_heading
from services.planner.core import REACHED, ApfBatch
from services.radio_bridge.sim_backend import FLYING, LANDED, SimDrones
from shared.obstacles import ObstacleField
from shared.scenario import Scenario
from swarmpath.summary import Trajectories, summarize

METHODS = ("swarmpath", "apf")
TICK_NS = 10_000_000
TICK_S = TICK_NS / 1e9
SETTLE_TOLERANCE_M = 0.05
HOVER_S = 1.0
DEFAULT_TIME_LIMIT_S = 120.0
TAKEOFF, MISSION, LANDING, DONE = range(4)


@dataclass
class TickFrame:
    """What one tick produced, for a recorder: per run r, drones (N,) in scenario order."""

    stamp_ns: int
    commands: list[tuple[int, str]]           # (run, command) sent this tick
    leader_position: np.ndarray               # (R, 3) [m, world]; APF method: drone 0's agent
    leader_velocity: np.ndarray               # (R, 3) [m/s, world]
    leader_phase: np.ndarray                  # (R,) planner phase index
    leader_progress: np.ndarray               # (R,)
    setpoint: np.ndarray                      # (R, N, 3) [m, world]
    setpoint_velocity: np.ndarray             # (R, N, 3) [m/s, world]
    offset: np.ndarray                        # (R, N, 3) [m]
    link: np.ndarray                          # (R, N) obstacle index or -1
    position: np.ndarray                      # (R, N, 3) simulated truth = mocap [m, world]
    velocity: np.ndarray                      # (R, N, 3) [m/s, world]
    mode: np.ndarray                          # (R, N) drone state index


@dataclass
class RunResult:
    """One run's outcome: trajectories over its mission window and its summary."""

    scenario: Scenario
    method: str
    trajectories: Trajectories
    leader_path: np.ndarray
    summary: dict = field(default_factory=dict)


class OfflineBatch:
    """R runs of one method, each with N drones (the same N for every run)."""

    def __init__(self, scenarios: list[Scenario], method: str = "swarmpath",
                 time_limit_s: float = DEFAULT_TIME_LIMIT_S, model: str = "point") -> None:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
        sizes = {len(s.drone_ids) for s in scenarios}
        if len(sizes) != 1:
            raise ValueError("every run of a batch needs the same number of drones")
        self.scenarios, self.method, self.time_limit_s, self.model = scenarios, method, time_limit_s, model
        r, n = len(scenarios), sizes.pop()
        self.r, self.n = r, n
        field_ = ObstacleField.from_runs([s.obstacles for s in scenarios])
        altitude = np.array([s.altitude for s in scenarios])
        if method == "swarmpath":
            self.planner = ApfBatch(np.array([s.start for s in scenarios]), np.array([s.goal for s in scenarios]),
                                    field_, [s.planner for s in scenarios], altitude)
            self.followers = FollowerBatch(np.array([s.slot_offsets() for s in scenarios]), field_,
                                           [s.impedance for s in scenarios], [s.follower for s in scenarios],
                                           np.array([course_heading(s) for s in scenarios]))
        else:
            starts = np.concatenate([s.start_slots()[:, :2] for s in scenarios])
            goals = np.concatenate([s.goal_slots()[:, :2] for s in scenarios])
            self.planner = ApfBatch(starts, goals, field_.repeat(n), [s.planner for s in scenarios for _ in range(n)],
                                    np.repeat(altitude, n), escape=False)
            self.followers = None
        self.sim = SimDrones([f"r{i}d{k}" for i in range(r) for k in range(n)],
                             np.concatenate([s.start_slots() for s in scenarios]), np.repeat(altitude, n),
                             model=model)
        self.goal_slots = np.array([s.goal_slots() for s in scenarios])              # (R, N, 3)
        self.run_phase = np.full(r, TAKEOFF)
        self.start_s = np.full(r, np.nan)
        self.land_s = np.full(r, np.nan)
        self.done_s = np.full(r, np.nan)
        self.hover_since = np.full(r, np.nan)
        self.t = 0.0
        self.ticks = 0

    def _leader_view(self, positions: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, ...]:
        if self.method == "swarmpath":
            return positions, velocities, self.planner.phase, self.planner.progress()
        agents = positions.reshape(self.r, self.n, 3)
        progress = self.planner.progress().reshape(self.r, self.n).min(axis=1)
        phase = self.planner.phase.reshape(self.r, self.n).min(axis=1)
        return agents.mean(axis=1), velocities.reshape(self.r, self.n, 3).mean(axis=1), phase, progress

    def _planned(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance the planners; setpoints, their velocities, offsets and links (R, N, ...)."""
        positions, velocities = self.planner.step(TICK_S)
        self._leader_velocity = velocities
        if self.followers is None:
            shape = (self.r, self.n, 3)
            return (positions.reshape(shape), velocities.reshape(shape), np.zeros(shape),
                    np.full((self.r, self.n), -1))
        if self.followers.setpoint is None:
            out = self.followers.start(positions)
        else:
            out = self.followers.step(TICK_S, positions, velocities)
        return out.setpoint, out.velocity, out.offset, out.link

    def _planner_done(self) -> np.ndarray:
        reached = self.planner.phase == REACHED
        return reached if self.method == "swarmpath" else reached.reshape(self.r, self.n).all(axis=1)

    def _command(self, runs: np.ndarray, name: str, sent: list[tuple[int, str]]) -> None:
        if not len(runs):
            return
        sent.extend((int(i), name) for i in runs)
        drone_idx = (runs[:, None] * self.n + np.arange(self.n)).ravel()
        if name in ("takeoff", "land"):
            self.sim.command(name, [self.sim.ids[i] for i in drone_idx])
        elif name == "start":
            self.planner.command("start", runs if self.method == "swarmpath" else drone_idx)

    def step(self, frame: bool = True) -> TickFrame | None:
        """One tick of every run; what it produced if ``frame`` (for recorders)."""
        sent: list[tuple[int, str]] = []
        if self.ticks == 0:
            self._command(np.arange(self.r), "takeoff", sent)
        flying = (self.sim.mode.reshape(self.r, self.n) == FLYING).all(axis=1)
        self.hover_since = np.where(flying & np.isnan(self.hover_since), self.t, self.hover_since)
        ready = np.flatnonzero((self.run_phase == TAKEOFF) & (self.t - self.hover_since >= HOVER_S - 1e-9))
        self._command(ready, "start", sent)
        self.run_phase[ready] = MISSION
        self.start_s[ready] = (self.ticks + 1) * TICK_S  # the stamp this tick is recorded with

        setpoint, sp_velocity, offset, link = self._planned()
        self.sim.set_setpoints(setpoint.reshape(-1, 3), sp_velocity.reshape(-1, 3))
        self.sim.step(TICK_S)
        self.t = (self.ticks + 1) * TICK_S
        self.ticks += 1

        pos = self.sim.position.reshape(self.r, self.n, 3)
        settled = (np.linalg.norm(pos - self.goal_slots, axis=2) <= SETTLE_TOLERANCE_M).all(axis=1)
        in_mission = self.run_phase == MISSION
        overdue = in_mission & (self.t - self.start_s >= self.time_limit_s)
        finishing = np.flatnonzero(in_mission & ((self._planner_done() & settled) | overdue))
        self._command(finishing, "land", sent)
        self.run_phase[finishing] = LANDING
        self.land_s[finishing] = self.t
        landed = (self.sim.mode.reshape(self.r, self.n) == LANDED).all(axis=1)
        finished = (self.run_phase == LANDING) & landed
        self.run_phase[finished] = DONE
        self.done_s[finished] = self.t

        self.position_now = pos
        self.leader_now = self.planner.positions3() if self.method == "swarmpath" else pos.mean(axis=1)
        if not frame:
            return None
        lp, lv, phase, progress = self._leader_view(self.planner.positions3(), self._leader_velocity)
        return TickFrame(self.ticks * TICK_NS, sent, lp, lv, phase, progress, setpoint, sp_velocity, offset,
                         link, pos.copy(), self.sim.velocity.reshape(self.r, self.n, 3).copy(),
                         self.sim.mode.reshape(self.r, self.n).copy())

    @property
    def done(self) -> bool:
        return bool((self.run_phase == DONE).all())

    def run(self, on_tick: Callable[[TickFrame], None] | None = None,
            on_progress: Callable[[float], None] | None = None) -> list[RunResult]:
        """Step until every run has landed; per-run results with summaries."""
        times: list[float] = []
        positions: list[np.ndarray] = []
        leaders: list[np.ndarray] = []
        hard_stop = self.time_limit_s + 120.0
        while not self.done and self.t < hard_stop:
            frame = self.step(frame=on_tick is not None)
            times.append(self.t)
            positions.append(self.position_now.copy())
            leaders.append(self.leader_now)
            if on_tick and frame is not None:
                on_tick(frame)
            if on_progress and self.ticks % 100 == 0:
                on_progress(self._fraction_done())
        t = np.array(times)
        all_pos = np.stack(positions, axis=2)          # (R, N, T, 3)
        all_leader = np.stack(leaders, axis=1)         # (R, T, 3)
        results = []
        for i, sc in enumerate(self.scenarios):
            started = not np.isnan(self.start_s[i])
            end = self.land_s[i] if not np.isnan(self.land_s[i]) else t[-1]
            window = (t >= self.start_s[i] - 1e-9) & (t <= end + 1e-9) if started else np.zeros(len(t), bool)
            traj = Trajectories(list(sc.drone_ids), t[window] - (self.start_s[i] if started else 0.0),
                                all_pos[i][:, window])
            result = RunResult(sc, self.method, traj, all_leader[i][window])
            result.summary = summarize(traj, sc, self.method, None, started=started)
            results.append(result)
        return results

    def _fraction_done(self) -> float:
        return float(np.mean(self.run_phase) / DONE)
