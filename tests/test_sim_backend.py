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


def test_step_response_matches_the_tracking_gains() -> None:
    """A small step (no saturation): overshoot exp(-zeta pi / sqrt(1 - zeta^2)), 2% settling ~ 4 / (zeta omega)."""
    sim = make()
    sim.command("takeoff", ["cf1"])
    run(sim, 6.0)
    start = sim.position[0].copy()
    step = 0.05
    sim.set_setpoint("cf1", start + np.array([step, 0.0, 0.0]), np.zeros(3))
    xs = []
    for _ in range(3000):
        sim.step(0.001)
        xs.append(sim.position[0, 0] - start[0])
    xs = np.array(xs)
    p = sim.params
    overshoot = (xs.max() - step) / step
    expected = np.exp(-p.zeta * np.pi / np.sqrt(1 - p.zeta**2))
    assert abs(overshoot - expected) < 0.002, (overshoot, expected)
    outside = np.flatnonzero(np.abs(xs - step) > 0.02 * step)
    settling = (outside[-1] + 1) * 0.001
    assert 0.6 * 4 / (p.zeta * p.omega) < settling < 1.2 * 4 / (p.zeta * p.omega), settling


def test_hover_holds_within_2_cm() -> None:
    sim = make()
    sim.command("takeoff")
    run(sim, 6.0)
    rng = np.random.default_rng(1)
    hover = sim.position.copy()
    worst = 0.0
    for _ in range(500):  # 5 s of setpoints computed from noisy (0.5 mm) mocap of a hovering drone
        sim.set_setpoints(np.arange(len(hover)), hover + rng.normal(0, 0.0005, hover.shape), np.zeros_like(hover))
        sim.step(0.01)
        worst = max(worst, float(np.abs(sim.position[:, 2] - 1.0).max()))
    assert worst < 0.02
