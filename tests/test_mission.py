"""The mission sequence shared by ``swarmpath run`` and the offline runner, on synthetic views."""

from __future__ import annotations

import numpy as np

from shared.messages import DRONE_STATES, SAFETY_REASON_PREFIX
from swarmpath import mission
from swarmpath.mission import MissionSequence, MissionTimes, MissionView

GOALS = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]] * 2)  # two runs of two drones
S = {name: DRONE_STATES.index(name) for name in DRONE_STATES}


def view(states: list[list[str | None]], positions: np.ndarray | None = None, reached: tuple[bool, ...] | None = None,
         reasons: list[str] | None = None) -> MissionView:
    state = np.array([[S[s] if s else mission.UNKNOWN for s in run] for run in states])
    runs = len(states)
    return MissionView(state, reasons or [""] * state.size, GOALS[:runs] + 1.0 if positions is None else positions,
                       np.array(reached if reached is not None else (False,) * runs))


def test_take_off_hover_start_land_done_in_order_and_on_time() -> None:
    seq = MissionSequence(2, GOALS, MissionTimes(hover_s=1.0))
    assert seq.step(0.0, view([["landed"] * 2] * 2)) == [(0, "takeoff"), (1, "takeoff")]
    assert seq.step(0.5, view([["flying", "taking_off"], ["flying", "flying"]])) == []
    assert list(seq.phase) == [mission.TAKEOFF, mission.HOVER]
    assert seq.step(1.49, view([["flying"] * 2] * 2)) == []  # run 0 just took off; run 1 hovers 0.99 s
    assert seq.step(1.5, view([["flying"] * 2] * 2)) == [(1, "start")]
    assert seq.step(2.5, view([["flying"] * 2] * 2)) == [(0, "start")]
    # the leader has arrived but one drone of run 1 is 6 cm off its slot: not yet
    off = GOALS.copy()
    off[1, 1, 0] += 0.06
    assert seq.step(3.0, view([["flying"] * 2] * 2, off, reached=(False, True))) == []
    assert seq.step(3.1, view([["flying"] * 2] * 2, GOALS, reached=(False, True))) == [(1, "land")]
    assert list(seq.phase) == [mission.MISSION, mission.LANDING] and seq.land_s[1] == 3.1
    assert seq.step(4.0, view([["flying"] * 2, ["landed", "landing"]], GOALS, reached=(True, True))) == [(0, "land")]
    seq.step(9.0, view([["landed", "landed"], ["landed", "landed"]]))
    assert seq.done and list(seq.done_s) == [9.0, 9.0] and seq.failure == [None, None]


def test_drones_brought_down_by_the_safety_rules_do_not_stall_the_mission() -> None:
    seq = MissionSequence(1, GOALS[:1], MissionTimes(hover_s=0.0))
    seq.step(0.0, view([["landed", "landed"]]))
    cut = [f"{SAFETY_REASON_PREFIX}mocap lost for 0.26 s, landing", ""]
    assert seq.step(1.0, view([["landing", "flying"]], reasons=cut)) == []
    assert seq.phase[0] == mission.HOVER  # one drone down by a rule, the other flying: taken off
    seq.step(1.0, view([["landing", "flying"]], reasons=cut))
    assert seq.phase[0] == mission.MISSION
    # the leader is there and the one drone still flying is on its slot: land, whatever the other does
    positions = GOALS[:1].copy()
    positions[0, 0] = np.nan
    assert seq.step(2.0, view([["landed", "flying"]], positions, reached=(True,), reasons=cut)) == [(0, "land")]


def test_a_drone_down_for_no_safety_reason_or_never_heard_of_is_not_taken_off() -> None:
    seq = MissionSequence(1, GOALS[:1], MissionTimes(takeoff_timeout_s=5.0))
    seq.step(0.0, view([["landed", "landed"]]))
    assert seq.step(1.0, view([["flying", None]])) == []
    assert seq.step(2.0, view([["flying", "landed"]])) == []
    assert seq.phase[0] == mission.TAKEOFF
    assert seq.step(5.5, view([["flying", "landed"]])) == [(0, "land")]
    assert seq.failure == ["timed out after 5 s waiting for take-off"]


def test_every_phase_has_a_time_limit() -> None:
    seq = MissionSequence(1, GOALS[:1], MissionTimes(hover_s=0.0, time_limit_s=10.0, land_timeout_s=3.0))
    flying = view([["flying", "flying"]])
    seq.step(0.0, view([["landed", "landed"]]))
    seq.step(1.0, flying)
    assert seq.step(1.0, flying) == [(0, "start")]
    assert seq.step(10.9, flying) == []
    assert seq.step(11.0, flying) == [(0, "land")]
    assert seq.failure == ["timed out after 10 s waiting for the swarm to reach the goal"]
    seq.step(14.0, view([["landing", "landed"]]))
    assert not seq.done
    seq.step(14.01, view([["landing", "landed"]]))
    assert seq.done and seq.phase[0] == mission.DONE
    assert seq.failure == ["timed out after 10 s waiting for the swarm to reach the goal"]  # the first reason stays


def test_take_off_waits_until_the_motion_capture_has_seen_every_drone() -> None:
    seq = MissionSequence(1, GOALS[:1], MissionTimes(takeoff_timeout_s=5.0))
    blind = GOALS[:1].copy()
    blind[0, 1] = np.nan  # no pose of the second drone yet
    assert seq.step(0.0, view([["landed", "landed"]], blind)) == []
    assert seq.step(1.0, view([["landed", "landed"]])) == [(0, "takeoff")]
    never = MissionSequence(1, GOALS[:1], MissionTimes(takeoff_timeout_s=5.0))
    never.step(0.0, view([["landed", "landed"]], blind))
    assert never.step(5.1, view([["landed", "landed"]], blind)) == [] and never.done
    assert never.failure == ["no pose of every drone within 5 s: not taking off"]


def test_a_run_cut_short_lands_if_it_is_up_and_has_not_failed() -> None:
    seq = MissionSequence(2, GOALS, MissionTimes(hover_s=1.0))
    assert seq.land_now(np.array([0, 1]), 0.0) == []  # nothing is up before the take-off
    seq.step(0.0, view([["landed"] * 2] * 2))
    seq.step(0.5, view([["flying"] * 2] * 2))
    seq.step(1.5, view([["flying"] * 2] * 2))  # both on the mission
    assert seq.land_now(np.array([1]), 2.0) == [(1, "land")]
    assert list(seq.phase) == [mission.MISSION, mission.LANDING] and seq.land_s[1] == 2.0
    assert seq.land_now(np.array([1]), 2.5) == []  # already landing: said once
    seq.step(3.0, view([["flying"] * 2, ["landed"] * 2]))
    assert seq.phase[1] == mission.DONE and seq.failure == [None, None]
