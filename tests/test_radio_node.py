"""The radio bridge node on a fake session: the last line before the drones trusts nothing it receives."""

from __future__ import annotations

import time

import numpy as np

from services.radio_bridge.core import STOP_REASON
from services.radio_bridge.node import RadioNode
from services.radio_bridge.sim_backend import SimBackend, SimDrones
from shared import messages as m
from tests.conftest import gate_scenario
from tests.support.fake_context import fake_context

DT = 0.01


class Flight:
    """A radio node on a fake bus with a clock of our own; the test plays the mocap and the followers."""

    def __init__(self, backend: type = SimBackend) -> None:
        self.scenario = gate_scenario()
        self.ctx, self.bus = fake_context("radio", self.scenario)
        sc = self.scenario
        self.sim = SimDrones(list(sc.drone_ids), sc.start_slots(), sc.altitude)
        self.backend = backend(self.sim)
        self.node = RadioNode(self.ctx, self.backend)
        self.t_s, self.t_ns = 0.0, time.time_ns()
        self.seq = 0

    def send(self, key: str, msg_cls: type[m.Message], stamp_ns: int | None = None, **fields) -> None:
        msg = msg_cls(stamp_ns=self.t_ns if stamp_ns is None else stamp_ns, seq=self.seq, **fields)
        self.seq += 1
        self.bus.put(key, m.encode(msg))

    def truth(self) -> dict[str, tuple[m.Vec3, m.Quat]]:
        """Every drone's true position, upright."""
        return {d: (tuple(map(float, self.sim.position[i])), m.IDENTITY_QUATERNION) for i, d in enumerate(self.sim.ids)}

    def frame(self, poses: dict[str, tuple[m.Vec3, m.Quat]], stamp_ns: int | None = None) -> None:
        """One mocap frame holding ``poses`` (drone id: position, orientation)."""
        self.send("swarm/mocap/main/frame", m.MocapFrame, stamp_ns, ids=tuple(poses),
                  positions=tuple(p for p, _ in poses.values()), orientations=tuple(q for _, q in poses.values()))

    def mocap(self) -> None:
        """A fresh frame of every drone's true pose (a perfect motion-capture system)."""
        self.frame(self.truth())

    def step(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / DT)):
            self.t_s += DT
            self.t_ns += int(DT * 1e9)
            self.mocap()
            if each is not None:
                each()
            self.node.tick(self.t_s, self.t_ns, DT)

    def take_off(self) -> None:
        self.send("swarm/cmd", m.Command, command="takeoff", drones=())
        self.step(5.0)
        assert all(self.sim.state(i) == "flying" for i in range(4))

    def reasons(self, drone: str) -> list[str]:
        return [s.reason for s in self.bus.messages(f"swarm/drone/{drone}/status", m.DroneStatus)]


def test_a_fast_velocity_feed_forward_cannot_fly_a_drone_out_of_the_arena() -> None:
    """Finding 1: position inside the arena, velocity 50 m/s toward the edge: the drone left the arena."""
    flight = Flight()
    flight.take_off()
    i = flight.sim.index["cf1"]
    hi = np.array(flight.scenario.arena.max)
    inside = tuple(float(v) for v in flight.sim.position[i])

    def attack() -> None:
        flight.send("swarm/drone/cf1/setpoint", m.Setpoint, position=inside, velocity=(50.0, 0.0, 0.0), yaw=0.0)

    track = []
    for _ in range(60):  # 6 s of the attack, as it was demonstrated
        flight.step(0.1, attack)
        track.append(flight.sim.position[i].copy())
    track = np.array(track)
    assert track[:, 0].max() <= hi[0], f"flew to x = {track[:, 0].max():.2f} m, the arena ends at {hi[0]}"
    assert any("velocity" in r and "capped" in r for r in flight.reasons("cf1"))


def test_velocity_is_capped_and_its_outward_part_removed_near_the_edge() -> None:
    flight = Flight()
    lo, hi = np.array(flight.scenario.arena.min), np.array(flight.scenario.arena.max)
    safety = flight.node.safety
    near_edge = np.array([hi[0] - 0.1, lo[1] + 0.1, 1.0])
    positions = np.array([[0.0, 0.0, 1.0], near_edge, near_edge])
    velocities = np.array([[30.0, 40.0, 0.0], [0.5, -0.5, 0.2], [-0.5, 0.5, 0.0]])
    safe, events = safety.safe_velocities(np.arange(3), positions, velocities)
    np.testing.assert_allclose(np.linalg.norm(safe[0]), safety.limits.max_speed_mps)
    np.testing.assert_allclose(safe[1], [0.0, 0.0, 0.2])
    np.testing.assert_allclose(safe[2], [-0.5, 0.5, 0.0])  # inward: kept
    assert [(e.drone, "capped" in e.reason, "edge" in e.reason) for e in events] == [(0, True, False),
                                                                                   (1, False, True)]


def test_a_measured_pose_outside_the_arena_holds_inside_then_lands() -> None:
    """Whatever put it there (wind, a bad estimator, a backend bug), a drone measured outside is brought in."""
    flight = Flight()
    flight.take_off()
    i = flight.sim.index["cf2"]
    hi = np.array(flight.scenario.arena.max)
    flight.sim.position[i, 0] = hi[0] + 0.4  # pushed out by something no rule controls
    flight.step(0.3)
    assert flight.sim.state(i) == "flying"
    assert flight.sim.reference[i, 0] <= hi[0]  # holding at the nearest point inside
    reasons = flight.reasons("cf2")
    assert any("outside the arena, holding inside" in r for r in reasons), reasons
    flight.step(1.0)
    assert flight.sim.state(i) in ("landing", "landed")
    assert any("left the arena, landing" in r for r in flight.reasons("cf2"))
    assert all(flight.sim.state(j) == "flying" for j in range(4) if j != i)


def test_stale_and_future_poses_do_not_feed_the_mocap_watchdog() -> None:
    flight = Flight()
    flight.take_off()

    def old_poses() -> None:  # replayed mocap a second old: the drone has no fresh pose
        flight.frame({d: ((0.0, 0.0, 1.0), m.IDENTITY_QUATERNION) for d in flight.sim.ids}, flight.t_ns - 10**9)

    flight.mocap = old_poses  # type: ignore[method-assign]
    flight.step(0.5)
    assert all(flight.sim.state(i) == "landing" for i in range(4))
    assert any("mocap lost" in r for r in flight.reasons("cf1"))
    assert flight.ctx.counters.stale_inputs >= 40  # one stale frame a tick


def test_an_oversized_command_is_refused_unread_and_counted() -> None:
    """Finding 3: one 20 MB Command froze the bridge's 100 Hz loop for 511 ms."""
    flight = Flight()
    huge = m.encode(m.Command(stamp_ns=flight.t_ns, seq=0, command="takeoff", drones=())) + b"\x00" * 20_000_000
    started = time.perf_counter()
    flight.bus.put("swarm/cmd", huge)
    flight.step(0.01)
    assert time.perf_counter() - started < 0.1
    assert flight.ctx.status(0).bad_inputs == 1
    assert flight.sim.state(0) == "landed"


def test_old_commands_are_not_acted_on() -> None:
    flight = Flight()
    flight.send("swarm/cmd", m.Command, stamp_ns=flight.t_ns - 60 * 10**9, command="takeoff", drones=())
    flight.step(0.5)
    assert flight.sim.state(0) == "landed" and flight.ctx.counters.stale_inputs == 1


def test_stopping_lands_the_drones_first() -> None:
    """Finding 7: told to stop, the bridge must not leave drones in the air."""
    flight = Flight()
    flight.take_off()
    assert flight.node._land_all_before_stopping()
    flight.send("swarm/cmd", m.Command, command="takeoff", drones=())  # ignored while stopping
    flight.step(8.0)
    assert not flight.sim.airborne().any()
    assert all(flight.reasons(d)[-1] == STOP_REASON for d in flight.sim.ids)


def test_stale_and_future_setpoints_are_not_flown() -> None:
    flight = Flight()
    flight.take_off()
    i = flight.sim.index["cf3"]
    here = tuple(float(v) for v in flight.sim.position[i])
    there = (here[0] + 0.3, here[1], here[2])
    for offset_s in (-5.0, +5.0):
        flight.send("swarm/drone/cf3/setpoint", m.Setpoint, stamp_ns=flight.t_ns + int(offset_s * 1e9),
                    position=there, velocity=(0.0, 0.0, 0.0), yaw=0.0)
        flight.step(0.02)
    assert abs(flight.sim.reference[i, 0] - here[0]) < 1e-9
    assert flight.ctx.counters.stale_inputs == 2


class HardwareLike:
    """A backend with no ground truth, as a radio backend is: the simulated drones, without the truth
    capability and with readiness (it receives the mocap poses instead, and is ready once each has one)."""

    def __init__(self, drones: SimDrones) -> None:
        self._sim = SimBackend(drones)
        self.forwarded: list[tuple[str, tuple[float, ...]]] = []

    def __getattr__(self, name: str):
        if name == "truth":  # the capability a real backend lacks
            raise AttributeError(name)
        return getattr(self._sim, name)

    def forward_poses(self, idx: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        self.forwarded += [(self._sim.ids[i], tuple(p)) for i, p in zip(idx, positions, strict=True)]

    def not_ready(self) -> list[str]:
        seen = {d for d, _ in self.forwarded}
        return [f"{d}: no mocap pose yet" for d in self._sim.ids if d not in seen]


def test_the_bridge_is_ready_only_once_its_backend_is() -> None:
    """A real backend is ready once every drone's mocap is live: the liveliness token waits for that."""
    flight = Flight(HardwareLike)
    cf4 = flight.sim.index["cf4"]

    def all_but_cf4() -> None:
        flight.frame({d: pose for d, pose in flight.truth().items() if d != flight.sim.ids[cf4]})

    for _ in range(20):
        flight.t_s += DT
        flight.t_ns += int(DT * 1e9)
        all_but_cf4()
        flight.node.tick(flight.t_s, flight.t_ns, DT)
    assert flight.bus.tokens == [], "not ready while cf4 has no mocap pose"
    flight.step(0.02)  # every drone's pose now
    assert flight.bus.tokens == ["swarm/alive/radio/main"]
    sim = Flight()
    sim.node.tick(DT, sim.t_ns, DT)
    assert sim.bus.tokens == ["swarm/alive/radio/main"]  # the sim backend: ready at its first tick


def test_only_a_simulating_backend_publishes_truth_and_fresh_poses_reach_the_backend() -> None:
    flight = Flight()
    flight.step(0.02)
    assert len(flight.bus.published["swarm/sim/truth"]) == 2, "the sim backend publishes its truth"
    other = Flight(HardwareLike)
    other.step(0.1)
    assert "swarm/sim/truth" not in other.bus.published
    forwarded = other.backend.forwarded
    assert len(forwarded) == 4 * 10 and {d for d, _ in forwarded} == set(other.sim.ids)
    assert len(other.bus.messages("swarm/drone/cf1/status", m.DroneStatus)) >= 1


def test_take_off_is_refused_for_a_drone_whose_mocap_pose_is_not_on_a_z_up_floor() -> None:
    """A Y-up system puts a drone on the floor at z = its horizontal y; a body defined upside down or a drone
    lying on its side is tilted: neither takes off, the others do."""
    flight = Flight()
    tilted = (float(np.sin(np.radians(45))), 0.0, 0.0, float(np.cos(np.radians(45))))  # 90 deg about x

    def lying() -> None:
        poses = flight.truth()
        (x, y, _), _ = poses["cf1"]
        poses["cf1"] = ((x, 0.0, y), m.IDENTITY_QUATERNION)
        poses["cf2"] = (poses["cf2"][0], tilted)
        flight.frame(poses)

    flight.step(0.05, lying)
    flight.send("swarm/cmd", m.Command, command="takeoff", drones=())
    flight.step(5.0, lying)
    states = {d: flight.sim.state(flight.sim.index[d]) for d in flight.sim.ids}
    assert states == {"cf1": "landed", "cf2": "landed", "cf3": "flying", "cf4": "flying"}
    assert any("mocap says z = 1.50 m before take-off: is the system Z-up?" in r for r in flight.reasons("cf1"))
    assert any("tilted 90 deg" in r for r in flight.reasons("cf2"))


def test_a_frame_s_rows_reach_their_drones_when_its_list_of_ids_changes() -> None:
    """The bridge maps a key's ids to drones once while they stay the same: a frame listing other drones, or
    the same in another order, or a drone it does not fly, on that key must still land each row on its drone."""
    flight = Flight(HardwareLike)
    where = {"cf1": (1.0, 0.0, 0.0), "cf2": (2.0, 0.0, 0.0), "cf3": (3.0, 0.0, 0.0), "cf4": (4.0, 0.0, 0.0)}
    q = m.IDENTITY_QUATERNION
    for ids in (("cf1", "cf2", "cf3", "cf4"), ("cf4", "cf3", "cf2", "cf1"), ("cf2", "stray"), ("cf2", "stray"),
                ("cf3",)):
        flight.t_ns += int(DT * 1e9)
        flight.t_s += DT
        flight.frame({d: (where.get(d, (9.0, 9.0, 0.0)), q) for d in ids})
        flight.node.tick(flight.t_s, flight.t_ns, DT)
    got = flight.backend.forwarded
    assert len(got) == 4 + 4 + 1 + 1 + 1
    assert all(position == where[drone] for drone, position in got)
    assert [d for d, _ in got[4:8]] == ["cf4", "cf3", "cf2", "cf1"]
