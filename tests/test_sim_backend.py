"""Simulated drones: state machine, smooth take-off and landing, tracking, estop."""

from __future__ import annotations

import numpy as np

from services.radio_bridge.sim_backend import EMERGENCY, FLYING, LANDED, SimDrones


def make() -> SimDrones:
    return SimDrones(["cf1", "cf2"], np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), altitude=1.0)


def run(sim: SimDrones, seconds: float, dt: float = 0.01) -> list[np.ndarray]:
    heights = []
    for _ in range(int(seconds / dt)):
        sim.step(dt)
        heights.append(sim.position[:, 2].copy())
    return heights


def test_landed_drones_ignore_setpoints_and_stay_put() -> None:
    sim = make()
    assert not sim.set_setpoint("cf1", np.array([5.0, 5.0, 1.0]), np.zeros(3))
    run(sim, 1.0)
    np.testing.assert_array_equal(sim.position[0], [0.0, 0.0, 0.0])
    assert sim.state(0) == "landed"


def test_takeoff_is_smooth_and_ends_flying_at_altitude() -> None:
    sim = make()
    sim.command("takeoff")
    heights = np.array(run(sim, 6.0))[:, 0]
    assert sim.mode[0] == FLYING
    assert abs(sim.position[0, 2] - 1.0) < 0.03
    assert np.abs(np.diff(heights)).max() < 0.01  # at most 1 m/s between 10 ms samples: no step
    assert heights.max() < 1.05  # little overshoot


def test_flying_drone_tracks_a_setpoint_then_lands() -> None:
    sim = make()
    sim.command("takeoff", ["cf1"])
    run(sim, 6.0)
    assert sim.state(1) == "landed"
    assert sim.set_setpoint("cf1", np.array([0.5, 0.2, 1.0]), np.zeros(3))
    run(sim, 3.0)
    np.testing.assert_allclose(sim.position[0], [0.5, 0.2, 1.0], atol=0.01)
    sim.command("land")
    run(sim, 6.0)
    assert sim.mode[0] == LANDED and sim.position[0, 2] == 0.0


def test_estop_cuts_motors_and_the_drone_falls() -> None:
    sim = make()
    sim.command("takeoff")
    run(sim, 6.0)
    sim.command("estop", ["cf2"])
    assert sim.mode[1] == EMERGENCY and sim.reason[1] == "emergency stop"
    heights = np.array(run(sim, 0.3))[:, 1]
    assert heights[-1] < 0.7  # free fall: 0.44 m in 0.3 s
    run(sim, 1.0)
    assert sim.position[1, 2] == 0.0 and sim.mode[1] == EMERGENCY
    assert sim.mode[0] == FLYING
