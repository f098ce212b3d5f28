"""Simulated drones: the radio bridge's ``sim`` backend. Pure: time passed in, vectorised.

Two models behind one interface: ``point`` (default: each drone tracks its reference with a second-order
response, natural frequency ``omega``, damping ratio ``zeta``, acceleration and speed capped) and
``quadrotor`` (services/radio_bridge/quadrotor.py: the identified Crazyflie 2.x attitude model under a
firmware-like position controller, with thrust and tilt limits). Both stand on the ground at z = 0.
Onboard states follow the Crazyflie's: landed -> taking_off -> flying -> landing -> landed,
and emergency (motors off: the drone falls and stays down). Take-off and landing move the
height reference along a smooth (smoothstep) profile, so the commanded height never steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.radio_bridge.backend import BackendOptions, DroneSnapshot, Truth
from services.radio_bridge.quadrotor import QuadrotorParams, position_control, so_rpy_derivatives
from shared.messages import DRONE_STATES, DroneState, MissionCommand
from shared.numeric import cap_norm
from shared.scenario import Scenario
from shared.units import GRAVITY

MODELS = ("point", "quadrotor")

LANDED, TAKING_OFF, FLYING, LANDING, EMERGENCY = (DRONE_STATES.index(s) for s in (
    DroneState.LANDED, DroneState.TAKING_OFF, DroneState.FLYING, DroneState.LANDING, DroneState.EMERGENCY))
"""Each state's code in the arrays: its index in ``DRONE_STATES``."""


@dataclass(frozen=True)
class SimParams:
    """Tracking response [rad/s, -], limits [m/s, m/s^2], take-off/landing speeds [m/s]."""

    omega: float = 6.0
    zeta: float = 0.9
    max_speed: float = 2.0
    max_accel: float = 6.0
    takeoff_speed: float = 0.5
    land_speed: float = 0.4
    substep_s: float = 0.005


def smoothstep(u: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero slope at both ends, for ``u`` in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class SimDrones:
    """N simulated drones; positions [m, world], velocities [m/s, world]."""

    def __init__(self, ids: list[str], initial_positions: np.ndarray, altitude: float | np.ndarray,
                 params: SimParams | None = None, model: str = "point",
                 quadrotor: QuadrotorParams | None = None) -> None:
        """``altitude``: take-off height [m], one for all or one per drone; ``model``: one of MODELS."""
        if model not in MODELS:
            raise ValueError(f"unknown drone model {model!r} (known: {', '.join(MODELS)})")
        self.model = model
        self.quad = quadrotor or QuadrotorParams()
        self.ids = list(ids)
        self.index = {d: i for i, d in enumerate(ids)}
        self.params = params or SimParams()
        n = len(ids)
        self.altitude = np.broadcast_to(np.asarray(altitude, dtype=float), (n,)).copy()
        self.position = np.array(initial_positions, dtype=float).reshape(n, 3)
        self.position[:, 2] = np.maximum(self.position[:, 2], 0.0)
        self.velocity = np.zeros((n, 3))
        self.rpy = np.zeros((n, 3))
        self.rpy_rate = np.zeros((n, 3))
        self.mode = np.full(n, LANDED)
        self.reference = self.position.copy()
        self.reference_velocity = np.zeros((n, 3))
        self.reason = [""] * n
        # vertical manoeuvre (take-off or landing): start height, end height, elapsed and duration [s]
        self._z_from = np.zeros(n)
        self._z_to = np.zeros(n)
        self._elapsed = np.zeros(n)
        self._duration = np.ones(n)

    def state(self, i: int) -> str:
        return DRONE_STATES[self.mode[i]]

    def _select(self, drones: list[str] | tuple[str, ...]) -> np.ndarray:
        if not drones:
            return np.arange(len(self.ids))
        return np.array([self.index[d] for d in drones if d in self.index], dtype=int)

    def _start_vertical(self, idx: np.ndarray, target_z: np.ndarray | float, speed: float) -> None:
        self._z_from[idx] = self.reference[idx, 2]
        self._z_to[idx] = target_z
        self._elapsed[idx] = 0.0
        self._duration[idx] = np.maximum(np.abs(target_z - self._z_from[idx]) / speed * 1.5, 0.1)
        self.reference_velocity[idx] = 0.0

    def command(self, name: str, drones: list[str] | tuple[str, ...] = (), reason: str = "") -> None:
        """Apply takeoff, land or estop to the listed drones (all if empty); ``reason`` goes in their status."""
        self.command_rows(name, self._select(drones), reason)

    def command_rows(self, name: str, idx: np.ndarray, reason: str = "") -> None:
        """:meth:`command` for drones ``idx`` (their indices)."""
        idx = np.asarray(idx, dtype=int)
        if name == MissionCommand.TAKEOFF:
            idx = idx[self.mode[idx] == LANDED]
            self.reference[idx] = self.position[idx]
            self.mode[idx] = TAKING_OFF
            self._start_vertical(idx, self.altitude[idx], self.params.takeoff_speed)
            self._set_reason(idx, reason)
        elif name == MissionCommand.LAND:
            idx = idx[(self.mode[idx] == TAKING_OFF) | (self.mode[idx] == FLYING)]
            self.reference[idx] = self.position[idx]
            self.mode[idx] = LANDING
            self._start_vertical(idx, 0.0, self.params.land_speed)
            self._set_reason(idx, reason)
        elif name == MissionCommand.ESTOP:
            self.mode[idx] = EMERGENCY
            self._set_reason(idx, reason or "emergency stop")

    def hold(self, i: int, reason: str = "", at: np.ndarray | None = None) -> None:
        """Hold drone ``i`` where it is now, or at ``at`` [m, world] (zero velocity reference)."""
        if self.mode[i] == FLYING:
            self.reference[i] = self.position[i] if at is None else at
            self.reference_velocity[i] = 0.0
            self.reason[i] = reason

    def airborne(self) -> np.ndarray:
        """Which drones are in the air under control (taking off, flying or landing)."""
        return (self.mode == TAKING_OFF) | (self.mode == FLYING) | (self.mode == LANDING)

    def _set_reason(self, idx: np.ndarray, reason: str) -> None:
        for i in idx:
            self.reason[int(i)] = reason

    def set_setpoint(self, drone_id: str, position: np.ndarray, velocity: np.ndarray) -> bool:
        """Track ``position``/``velocity`` if the drone is flying; False if it ignored it."""
        i = self.index.get(drone_id)
        if i is None or self.mode[i] != FLYING:
            return False
        self.reference[i] = position
        self.reference_velocity[i] = velocity
        return True

    def set_setpoints(self, idx: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Setpoints of drones ``idx`` (k,): positions and velocities (k, 3) [m, m/s, world]; only flying
        drones take theirs."""
        flying = self.mode[idx] == FLYING
        self.reference[idx[flying]] = positions[flying]
        self.reference_velocity[idx[flying]] = velocities[flying]

    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` [s]; flight states change at the end of a step (take-off
        and landing complete there)."""
        if self.model == "quadrotor":
            self._step_quadrotor(dt)
        else:
            self._step_point(dt)

    def _advance_vertical(self, vertical: np.ndarray, h: float) -> None:
        self._elapsed[vertical] += h
        u = self._elapsed[vertical] / self._duration[vertical]
        z_from, z_to = self._z_from[vertical], self._z_to[vertical]
        self.reference[vertical, 2] = z_from + (z_to - z_from) * smoothstep(u)

    def _step_quadrotor(self, dt: float) -> None:
        """Position control once per step (the firmware's 100 Hz), attitude dynamics in 2 ms substeps."""
        q = self.quad
        vertical = (self.mode == TAKING_OFF) | (self.mode == LANDING)
        if vertical.any():
            self._advance_vertical(vertical, dt)
        moving = self.mode != LANDED
        if not moving.any():
            return
        idx = np.flatnonzero(moving)
        cmd_rpy, cmd_thrust = position_control(self.position[idx], self.velocity[idx], self.reference[idx],
                                               self.reference_velocity[idx], np.zeros(len(idx)), q)
        off = self.mode[idx] == EMERGENCY  # motors cut: no thrust, no attitude control
        cmd_thrust[off] = -q.acc_coef / q.cmd_f_coef
        cmd_rpy[off] = 0.0
        steps = max(1, int(np.ceil(dt / q.attitude_substep_s)))
        h = dt / steps
        p, v, rpy, rate = self.position[idx], self.velocity[idx], self.rpy[idx], self.rpy_rate[idx]
        for _ in range(steps):
            accel, rpy_acc = so_rpy_derivatives(rpy, rate, cmd_rpy, cmd_thrust, q)
            rate = rate + np.where(off[:, None], 0.0, rpy_acc) * h
            rpy = rpy + rate * h
            v = v + accel * h
            p = p + v * h
            below = p[:, 2] < 0.0
            if below.any():  # the ground holds the drone up and stops it
                p[below, 2] = 0.0
                v[below] = 0.0
        self.position[idx], self.velocity[idx], self.rpy[idx], self.rpy_rate[idx] = p, v, rpy, rate
        if vertical.any():
            self._finish_vertical()
            landed = self.mode == LANDED
            self.rpy[landed] = 0.0
            self.rpy_rate[landed] = 0.0

    def _step_point(self, dt: float) -> None:
        """Second-order tracking in substeps of at most ``substep_s``."""
        steps = max(1, int(np.ceil(dt / self.params.substep_s)))
        h = dt / steps
        p = self.params
        vertical = (self.mode == TAKING_OFF) | (self.mode == LANDING)
        falling = self.mode == EMERGENCY
        still = self.mode == LANDED
        any_vertical, any_falling, any_still = vertical.any(), falling.any(), still.any()
        speed_cap = np.where(falling, np.inf, p.max_speed)[:, None] if any_falling else p.max_speed
        kp, kd = p.omega**2, 2 * p.zeta * p.omega
        for _ in range(steps):
            if any_vertical:
                self._advance_vertical(vertical, h)
            accel = cap_norm(kp * (self.reference - self.position) + kd * (self.reference_velocity - self.velocity),
                             p.max_accel)
            if any_falling:
                accel[falling] = (0.0, 0.0, -GRAVITY)
            self.velocity = cap_norm(self.velocity + accel * h, speed_cap)
            if any_still:
                self.velocity[still] = 0.0
            self.position += self.velocity * h
            below = self.position[:, 2] < 0.0
            if below.any():
                self.position[below, 2] = 0.0
                self.velocity[below & (self.velocity[:, 2] < 0), 2] = 0.0
                self.velocity[below & falling] = 0.0
        if any_falling:
            grounded = falling & (self.position[:, 2] <= 0.0)
            self.velocity[grounded] = 0.0
        if any_vertical:
            self._finish_vertical()

    def _finish_vertical(self) -> None:
        done_up = (self.mode == TAKING_OFF) & (self._elapsed >= self._duration) \
            & (np.abs(self.position[:, 2] - self.altitude) < 0.03)
        self.mode[done_up] = FLYING
        self.reference_velocity[done_up] = 0.0
        done_down = (self.mode == LANDING) & (self._elapsed >= self._duration) & (self.position[:, 2] < 0.02)
        self.position[done_down, 2] = 0.0
        self.velocity[done_down] = 0.0
        self.mode[done_down] = LANDED


FULL_BATTERY_V = 4.15
BATTERY_DRAIN_V_PER_S = 0.0015
"""A simulated battery: full at start, drained linearly with time in the air or not [V, V/s]."""


class SimBackend:
    """The ``sim`` adapter of :class:`~services.radio_bridge.backend.DroneBackend`: :class:`SimDrones` with a
    simulated battery and a perfect link; the only backend with ground truth to publish."""

    def __init__(self, drones: SimDrones) -> None:
        self.sim = drones
        self.ids, self.index = drones.ids, drones.index
        self.elapsed_s = 0.0

    def command(self, name: str, idx: Sequence[int], reason: str = "") -> None:
        self.sim.command_rows(name, np.asarray(idx, dtype=int), reason)

    def hold(self, i: int, reason: str, at: np.ndarray | None = None) -> None:
        self.sim.hold(i, reason, at)

    def set_setpoints(self, idx: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> None:
        self.sim.set_setpoints(idx, positions, velocities)

    def forward_poses(self, idx: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        """A simulated drone knows where it is: mocap poses are not needed on board."""

    def set_reason(self, i: int, reason: str) -> None:
        self.sim.reason[i] = reason

    def airborne(self) -> np.ndarray:
        return self.sim.airborne()

    def step(self, dt: float) -> None:
        self.sim.step(dt)
        self.elapsed_s += dt

    def snapshot(self, i: int) -> DroneSnapshot:
        return DroneSnapshot(self.sim.state(i), FULL_BATTERY_V - BATTERY_DRAIN_V_PER_S * self.elapsed_s, 1.0,
                             self.sim.reason[i])

    def states(self) -> list[tuple[str, str]]:
        return list(zip(map(DRONE_STATES.__getitem__, self.sim.mode.tolist()), self.sim.reason, strict=True))

    def truth(self) -> Truth:
        return Truth(tuple(self.ids), self.sim.position, self.sim.velocity)

    def close(self) -> None:
        pass


def make_sim_backend(scenario: Scenario, options: BackendOptions) -> SimBackend:
    """``--backend sim [--model point|quadrotor]``: the scenario's drones on the ground at their start slots."""
    return SimBackend(SimDrones(list(scenario.drone_ids), scenario.start_slots(), scenario.altitude,
                                model=options.model))
