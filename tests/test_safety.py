"""Ground-side safety rules, on the pure monitor."""

from __future__ import annotations

import numpy as np

from services.radio_bridge.safety import HOLD, LAND, SafetyLimits, SafetyMonitor
from shared.scenario import Arena

ARENA = Arena((-4.0, -3.0, 0.0), (3.0, 3.0, 2.0))


def flying_monitor() -> SafetyMonitor:
    mon = SafetyMonitor(2, SafetyLimits(arena=ARENA))
    mon.set_airborne(0.0, np.array([True, True]))
    mon.poses_seen(np.arange(2), 0.0)
    return mon


def pose(mon: SafetyMonitor, i: int, t: float) -> None:
    mon.poses_seen(np.array([i]), t)


def setpoint(mon: SafetyMonitor, i: int, position, t: float) -> tuple[np.ndarray | None, object]:
    """One drone's setpoint through the filter: the position to track (None if refused) and its event."""
    accepted, clamped, events = mon.filter_setpoints(np.array([i]), np.array([position], dtype=float), t)
    return (clamped[0] if accepted[0] else None), (events[0] if events else None)


def feed(mon: SafetyMonitor, t: float, drones=(0, 1), position=(0.0, 0.0, 1.0)) -> None:
    for i in drones:
        pose(mon, i, t)
        setpoint(mon, i, position, t)


def test_setpoints_stopping_hold_then_land() -> None:
    mon = flying_monitor()
    feed(mon, 0.0)
    for t in np.arange(0.01, 0.3, 0.01):
        feed(mon, t, drones=(1,))  # drone 0's follower is gone; drone 1 goes on
        pose(mon, 0, t)
        assert mon.check(t) == []
    t, events = 0.3, []
    while t < 2.5:
        t += 0.01
        feed(mon, t, drones=(1,))
        pose(mon, 0, t)
        events += [(round(t, 2), e.drone, e.action) for e in mon.check(t)]
    assert [(d, a) for _, d, a in events] == [(0, HOLD), (0, LAND)]
    assert 0.3 <= events[0][0] <= 0.32 and 2.0 <= events[1][0] <= 2.02


def test_setpoints_coming_back_end_the_hold() -> None:
    mon = flying_monitor()
    feed(mon, 0.0)
    pose(mon, 0, 0.2)
    pose(mon, 1, 0.2)
    assert [e.action for e in mon.check(0.35)] == [HOLD, HOLD]
    feed(mon, 0.4)
    assert mon.check(0.41) == []
    assert not mon.holding[0]


def test_stale_mocap_lands_even_with_setpoints() -> None:
    mon = flying_monitor()
    for t in np.arange(0.0, 1.0, 0.01):
        setpoint(mon, 0, (0.0, 0.0, 1.0), t)
        pose(mon, 1, t)
        setpoint(mon, 1, (0.0, 0.0, 1.0), t)
        events = mon.check(t)
        if events:
            break
    assert [(e.drone, e.action) for e in events] == [(0, LAND)]
    assert "mocap lost" in events[0].reason and 0.25 < t <= 0.27


def test_out_of_arena_setpoints_are_clamped_and_jumps_refused() -> None:
    mon = flying_monitor()
    position, event = setpoint(mon, 0, (10.0, 0.0, 1.0), 0.0)
    np.testing.assert_array_equal(position, [3.0, 0.0, 1.0])
    assert "outside the arena" in event.reason
    position, event = setpoint(mon, 0, (2.0, 0.0, 1.0), 0.01)
    assert position is None and "jump of 1.00 m refused" in event.reason
    position, event = setpoint(mon, 0, (2.9, 0.0, 1.0), 0.02)
    assert position is not None and event is None


def test_landed_drones_are_not_watched() -> None:
    mon = SafetyMonitor(1, SafetyLimits(arena=ARENA))
    assert mon.check(100.0) == []
    mon.set_airborne(100.0, np.array([True]))
    assert [e.action for e in mon.check(100.3)] == [LAND]  # took off without mocap: land at once


def test_told_to_stop_the_core_lands_what_is_up_takes_only_an_estop_and_is_over_once_all_are_down() -> None:
    from services.radio_bridge.core import STOP_LANDING_TIMEOUT_S, STOP_REASON, RadioCore
    from services.radio_bridge.sim_backend import SimBackend, SimDrones
    from shared.messages import DroneState, MissionCommand
    from tests.conftest import gate_scenario

    sc = gate_scenario()
    backend = SimBackend(SimDrones(list(sc.drone_ids), sc.start_slots(), sc.altitude))
    core = RadioCore(backend, SafetyLimits(arena=sc.arena))
    everyone = np.arange(len(sc.drone_ids))

    def tick(now_s: float) -> None:  # the mocap sees every drone where it is
        core.poses(everyone, backend.truth().positions, None, now_s)
        core.step(now_s, 0.01)

    t = 0.0
    tick(t)
    core.command(MissionCommand.TAKEOFF, ["cf1", "cf2"])
    while t < 1.0:
        t += 0.01
        tick(t)
    assert core.accepts(MissionCommand.START) and not core.stopping
    assert core.begin_stop(t) == ["cf1", "cf2"]  # the two in the air, not the two on the floor
    assert [backend.snapshot(i).reason for i in (0, 1)] == [STOP_REASON, STOP_REASON]
    assert not core.accepts(MissionCommand.TAKEOFF) and core.accepts(MissionCommand.ESTOP)
    assert not core.stop_over(t)
    while not core.stop_over(t) and t < 30.0:
        t += 0.01
        tick(t)
    assert t < STOP_LANDING_TIMEOUT_S and all(s == DroneState.LANDED for s, _ in backend.states())
