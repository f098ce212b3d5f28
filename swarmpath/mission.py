"""The mission sequence: take off, hover, start, reach the goal and settle, land. Pure: time passed in.

One sequence for ``swarmpath run`` (one run, on the wall clock, watching the bus) and the offline
runner (R runs at once, on its virtual clock): each calls :meth:`MissionSequence.step` with what it sees
and sends the commands it returns. Vectorised over runs.

Per run: ``takeoff`` once the motion capture has seen every drone (a drone taking off blind would be
landed by the mocap watchdog); once every drone is flying (or was brought down by the safety rules),
hover ``hover_s``; ``start``; once the leader has reached the goal and every drone still flying is
settled on its goal slot, ``land``; done once every drone is down. A phase that overruns its time limit
lands the run (if it is up) and says why in ``failure``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from shared.messages import DRONE_STATES, SAFETY_REASON_PREFIX, DroneState
from shared.numeric import norm_along

TAKEOFF, HOVER, MISSION, LANDING, DONE = range(5)
PHASE_NAMES = ("takeoff", "hover", "mission", "landing", "done")
HOVER_S = 1.0
SETTLE_TOLERANCE_M = 0.05
FLYING = DRONE_STATES.index(DroneState.FLYING)
DOWN = np.isin(DRONE_STATES, (DroneState.LANDED, DroneState.LANDING, DroneState.EMERGENCY))
"""Per state index: the drone is no longer on the mission."""
ON_GROUND = np.isin(DRONE_STATES, (DroneState.LANDED, DroneState.EMERGENCY))
UNKNOWN = -1
"""State index of a drone nobody has heard of yet."""


@dataclass(frozen=True)
class MissionTimes:
    """How long each step may take [s] (mission time limit counted from ``start``)."""

    hover_s: float = HOVER_S
    takeoff_timeout_s: float = 30.0
    time_limit_s: float = 120.0
    land_timeout_s: float = 30.0


@dataclass
class MissionView:
    """What a run looks like now, per run r and drone (scenario order)."""

    state: np.ndarray
    """(R, N) index into ``DRONE_STATES``, or ``UNKNOWN``."""
    reasons: Sequence[str]
    """(R * N,) run-major: each drone's status reason (a safety rule's starts with ``SAFETY_REASON_PREFIX``)."""
    position: np.ndarray
    """(R, N, 3) [m, world] measured; NaN where unknown."""
    leader_reached: np.ndarray
    """(R,) bool: the virtual leader (or, without one, every drone's own planner) is at the goal."""

    @cached_property
    def safety_down(self) -> np.ndarray:
        """(R, N) bool: the drone's reason is a safety rule's (it was brought down by one, if it is down)."""
        return np.array([r.startswith(SAFETY_REASON_PREFIX) for r in self.reasons], bool).reshape(self.state.shape)


def took_off(view: MissionView) -> np.ndarray:
    """(R,) every drone flying, or down by the safety rules."""
    known = view.state != UNKNOWN
    down = known & DOWN[np.maximum(view.state, 0)]
    return (known & ((view.state == FLYING) | (down & view.safety_down))).all(axis=1)


def at_goal(view: MissionView, goal_slots: np.ndarray, tolerance_m: float = SETTLE_TOLERANCE_M) -> np.ndarray:
    """(R,) the leader has arrived and every drone still flying is within ``tolerance_m`` of its goal slot
    ``goal_slots`` (R, N, 3) [m, world]; true as well when no drone is left flying."""
    known = view.state != UNKNOWN
    flying = ~(known & DOWN[np.maximum(view.state, 0)])
    settled = norm_along(view.position - goal_slots, axis=2) <= tolerance_m  # NaN position: not settled
    return ~flying.any(axis=1) | (view.leader_reached & (settled | ~flying).all(axis=1))


def all_down(view: MissionView) -> np.ndarray:
    """(R,) every drone landed or cut off."""
    return ((view.state != UNKNOWN) & ON_GROUND[np.maximum(view.state, 0)]).all(axis=1)


class MissionSequence:
    """The mission steps of R runs; ``phase`` (R,), and per run the times [s] each step began (NaN: not yet)."""

    def __init__(self, runs: int, goal_slots: np.ndarray, times: MissionTimes | None = None) -> None:
        """``goal_slots``: (R, N, 3) [m, world] where each drone ends."""
        self.times = times or MissionTimes()
        self.goal_slots = np.asarray(goal_slots, dtype=float)
        self.phase = np.full(runs, TAKEOFF)
        self.asked_s = np.full(runs, np.nan)
        """When each run's sequence began [s]: take-off waits for a pose of every drone from then on."""
        self.takeoff_s = np.full(runs, np.nan)
        self.hover_s = np.full(runs, np.nan)
        self.start_s = np.full(runs, np.nan)
        self.land_s = np.full(runs, np.nan)
        self.done_s = np.full(runs, np.nan)
        self.failure: list[str | None] = [None] * runs

    @property
    def done(self) -> bool:
        return bool((self.phase == DONE).all())

    def _fail(self, runs: np.ndarray, why: str) -> None:
        for r in runs:
            self.failure[int(r)] = self.failure[int(r)] or why

    def land_now(self, runs: np.ndarray, now_s: float) -> list[tuple[int, str]]:
        """Cut the listed runs short at ``now_s`` [s]: those up (taking off, hovering, on the mission) land; the
        commands (run, name) to send. A run cut short has not failed (a benchmark that has measured enough)."""
        up = np.zeros(len(self.phase), bool)
        up[np.asarray(runs, dtype=int)] = True
        up &= ((self.phase == TAKEOFF) & ~np.isnan(self.takeoff_s)) | (self.phase == HOVER) | (self.phase == MISSION)
        chosen = np.flatnonzero(up)
        self.phase[chosen] = LANDING
        self.land_s[chosen] = now_s
        return [(int(r), "land") for r in chosen]

    def step(self, now_s: float, view: MissionView) -> list[tuple[int, str]]:
        """The commands (run, name) to send at ``now_s`` [s], given what each run looks like."""
        t, sent = self.times, []

        def move(runs: np.ndarray, phase: int, stamps: np.ndarray | None, command: str | None) -> None:
            runs = np.flatnonzero(runs)
            self.phase[runs] = phase
            if stamps is not None:
                stamps[runs] = now_s
            if command:
                sent.extend((int(r), command) for r in runs)

        phase = self.phase.copy()  # each run takes at most one step per call
        if (phase == TAKEOFF).any():
            if np.isnan(self.asked_s).any():
                self.asked_s[np.isnan(self.asked_s)] = now_s
            seen = ~np.isnan(view.position[..., 0]).any(axis=1)  # mocap live for every drone: take off
            first = (phase == TAKEOFF) & np.isnan(self.takeoff_s) & seen
            move(first, TAKEOFF, self.takeoff_s, "takeoff")
            blind = (phase == TAKEOFF) & np.isnan(self.takeoff_s) & ~seen & (now_s - self.asked_s > t.takeoff_timeout_s)
            self._fail(np.flatnonzero(blind), f"no pose of every drone within {t.takeoff_timeout_s:.0f} s: "
                                              "not taking off")
            move(blind, DONE, self.done_s, None)
            waiting = (phase == TAKEOFF) & ~first
            if waiting.any():
                up = took_off(view)
                move(waiting & up, HOVER, self.hover_s, None)
                late = waiting & ~up & (now_s - self.takeoff_s > t.takeoff_timeout_s)
                self._fail(np.flatnonzero(late), f"timed out after {t.takeoff_timeout_s:.0f} s waiting for take-off")
                move(late, LANDING, self.land_s, "land")
        if (phase == HOVER).any():
            move((phase == HOVER) & (now_s - self.hover_s >= t.hover_s - 1e-9), MISSION, self.start_s, "start")
        if (phase == MISSION).any():
            in_mission = phase == MISSION
            arrived = in_mission & at_goal(view, self.goal_slots)
            overdue = in_mission & ~arrived & (now_s - self.start_s >= t.time_limit_s)
            self._fail(np.flatnonzero(overdue), f"timed out after {t.time_limit_s:.0f} s waiting for the swarm to "
                                                "reach the goal")
            move(arrived | overdue, LANDING, self.land_s, "land")
        if (phase == LANDING).any():
            landing = phase == LANDING
            down = all_down(view)
            move(landing & down, DONE, self.done_s, None)
            stuck = landing & ~down & (now_s - self.land_s > t.land_timeout_s)
            self._fail(np.flatnonzero(stuck), f"timed out after {t.land_timeout_s:.0f} s waiting for landing")
            move(stuck, DONE, self.done_s, None)
        return sent
