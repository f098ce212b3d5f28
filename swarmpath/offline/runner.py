"""Offline experiments: the services' own cores and simulated drones, stepped on a virtual clock.

No Zenoh and no wall clock: the same input gives the same output, to the bit. Many runs (a
sweep, a set of forests) step together as one batch, vectorised over runs and drones.

Each run follows the mission sequence of ``swarmpath run`` (``swarmpath/mission.py``: take off, hover,
start, reach the goal and settle, land), and its drones are flown by the radio bridge's own core
(``services/radio_bridge/core.py``) over the ``sim`` backend: every setpoint passes the same safety rules
(arena clamp, jump refusal, velocity limits, watchdogs) as in a live flight, and what they did is in the
summary's ``safety_events``. Everything a tick does is stamped with the time at its end.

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
from services.planner.core import REACHED, ApfBatch, scenario_guide
from services.radio_bridge.core import RadioCore
from services.radio_bridge.safety import SafetyLimits
from services.radio_bridge.sim_backend import SimBackend, SimDrones
from shared.messages import SAFETY_REASON_PREFIX
from shared.obstacles import ObstacleField
from shared.scenario import Scenario
from swarmpath.analysis.summary import SafetyEvents, Trajectories, summarize
from swarmpath.mission import DONE, MissionSequence, MissionTimes, MissionView

METHODS = ("swarmpath", "apf")
TICK_NS = 10_000_000
TICK_S = TICK_NS / 1e9
DEFAULT_TIME_LIMIT_S = 120.0
HARD_STOP_AFTER_S = 120.0
"""How long past the mission time limit a batch may step at most [s, simulated] (the sequence's own take-off
and landing limits end every run before that)."""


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
    reasons: list[str]                        # (R * N,) each drone's status reason, run-major


@dataclass
class RunResult:
    """One run's outcome: trajectories over its mission window and its summary."""

    scenario: Scenario
    method: str
    trajectories: Trajectories
    leader_path: np.ndarray
    summary: dict = field(default_factory=dict)
    simulated_s: float = 0.0
    """How long the run was stepped, from t = 0 until every drone was down (or the batch stopped) [s, simulated]."""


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
                                    field_, [s.planner for s in scenarios], altitude,
                                    guides=[scenario_guide(s) for s in scenarios])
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
        self.radio = RadioCore(SimBackend(self.sim), SafetyLimits(arena=scenarios[0].arena),
                               arenas=[s.arena for s in scenarios for _ in range(n)])
        self.everyone = np.arange(r * n)
        self.mission = MissionSequence(r, np.array([s.goal_slots() for s in scenarios]),
                                       MissionTimes(time_limit_s=time_limit_s))
        self.t = 0.0
        self.ticks = 0
        self._reasons = list(self.sim.reason)
        self.safety_events: list[SafetyEvents] = [{d: [] for d in s.drone_ids} for s in scenarios]
        """Per run and drone: {"time_s", "reason"}, the time [s, simulated] from t = 0 until the results."""

    @property
    def start_s(self) -> np.ndarray:
        """(R,) when each run was started [s, simulated] (NaN: never)."""
        return self.mission.start_s

    @property
    def land_s(self) -> np.ndarray:
        """(R,) when each run was told to land [s, simulated] (NaN: never)."""
        return self.mission.land_s

    @property
    def done_s(self) -> np.ndarray:
        """(R,) when each run had every drone down [s, simulated] (NaN: not yet)."""
        return self.mission.done_s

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

    def _command(self, commands: list[tuple[int, str]]) -> None:
        """The mission sequence's commands: take-off and landing to the radio core, start to the planner."""
        for name in ("takeoff", "land", "start"):
            runs = np.array([r for r, c in commands if c == name], dtype=int)
            if not len(runs):
                continue
            drone_idx = (runs[:, None] * self.n + np.arange(self.n)).ravel()
            if name == "start":
                self.planner.command("start", runs if self.method == "swarmpath" else drone_idx)
            else:
                self.radio.command_rows(name, np.asarray(drone_idx, dtype=int))

    def _view(self) -> MissionView:
        return MissionView(self.sim.mode.reshape(self.r, self.n), self.sim.reason,
                           self.sim.position.reshape(self.r, self.n, 3), self._planner_done())

    def _note_safety_events(self) -> None:
        """A drone's safety reason each time it changes, as a recording's statuses show it."""
        if self.sim.reason == self._reasons:
            return
        for i, (now, before) in enumerate(zip(self.sim.reason, self._reasons, strict=True)):
            if now != before and now.startswith(SAFETY_REASON_PREFIX):
                run, k = divmod(i, self.n)
                drone_id = self.scenarios[run].drone_ids[k]
                seen = self.safety_events[run][drone_id]
                if not seen or seen[-1]["reason"] != now[len(SAFETY_REASON_PREFIX):]:
                    seen.append({"time_s": self.t, "reason": now[len(SAFETY_REASON_PREFIX):]})
        self._reasons = list(self.sim.reason)

    def step(self, frame: bool = True) -> TickFrame | None:
        """One tick of every run; what it produced if ``frame`` (for recorders)."""
        now = (self.ticks + 1) * TICK_S  # the stamp of everything this tick does
        setpoint, sp_velocity, offset, link = self._planned()
        self.radio.poses(self.everyone, self.sim.position.copy(), None, now)
        self.radio.setpoints(self.everyone, setpoint.reshape(-1, 3), sp_velocity.reshape(-1, 3), now)
        self.radio.step(now, TICK_S)
        self.t = now
        self.ticks += 1
        sent = self.mission.step(now, self._view())
        self._command(sent)
        self._note_safety_events()

        pos = self.sim.position.reshape(self.r, self.n, 3)
        self.position_now = pos
        self.leader_now = self.planner.positions3() if self.method == "swarmpath" else pos.mean(axis=1)
        if not frame:
            return None
        lp, lv, phase, progress = self._leader_view(self.planner.positions3(), self._leader_velocity)
        return TickFrame(self.ticks * TICK_NS, sent, lp, lv, phase, progress, setpoint, sp_velocity, offset,
                         link, pos.copy(), self.sim.velocity.reshape(self.r, self.n, 3).copy(),
                         self.sim.mode.reshape(self.r, self.n).copy(), list(self.sim.reason))

    @property
    def done(self) -> bool:
        return self.mission.done

    def run(self, on_tick: Callable[[TickFrame], None] | None = None,
            on_progress: Callable[[float], None] | None = None) -> list[RunResult]:
        """Step until every run has landed; per-run results with summaries."""
        times: list[float] = []
        positions: list[np.ndarray] = []
        leaders: list[np.ndarray] = []
        hard_stop = self.time_limit_s + HARD_STOP_AFTER_S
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
            result = RunResult(sc, self.method, traj, all_leader[i][window],
                               simulated_s=float(t[-1] if np.isnan(self.done_s[i]) else self.done_s[i]))
            origin = self.start_s[i] if started else 0.0  # relative to the start, as from a recording
            events = {d: [{**e, "time_s": round(e["time_s"] - origin, 3)} for e in seen]
                      for d, seen in self.safety_events[i].items()}
            result.summary = summarize(traj, sc, self.method, None, started=started, safety_events=events)
            results.append(result)
        return results

    def _fraction_done(self) -> float:
        return float(np.mean(self.mission.phase) / DONE)
