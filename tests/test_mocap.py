"""Simulated mocap effects (pure core) and, with real processes, a drone whose mocap stops lands."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
import pytest

from services.mocap_bridge.sim_mocap import SimMocap
from shared import messages as m
from shared.scenario import MocapParams
from swarmpath.live.processes import ProcessGroup
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until

MS = 1_000_000


def frames(mocap: SimMocap, seconds: float, truth_hz: float = 500.0) -> list[tuple[int, int, list]]:
    """Feed truth at ``truth_hz`` for ``seconds``; (release time, stamp, [(id, position)]) of every frame."""
    out = []
    step = int(1e9 / truth_hz)
    truth = np.array([(1.0, 2.0, 1.0), (0.0, 0.0, 1.0)])
    for k in range(int(seconds * truth_hz)):
        now = k * step
        mocap.capture(now, ("cf1", "cf2"), truth)
        out += [(now, frame.stamp_ns, [(b.name, b.position) for b in frame.bodies]) for frame in mocap.due(now)]
    return out


def test_rate_latency_and_noise() -> None:
    out = frames(SimMocap(["cf1", "cf2"], MocapParams(rate_hz=100, noise_m=0.0005, latency_s=0.005)), 2.0)
    stamps = np.array([s for _, s, _ in out])
    assert abs(len(out) - 200) <= 2
    np.testing.assert_allclose(np.diff(stamps), 10 * MS, atol=2 * MS)
    delays = np.array([released - stamp for released, stamp, _ in out])
    assert delays.min() >= 5 * MS and delays.max() <= 7 * MS
    x = np.array([frame[0][1][0] for _, _, frame in out])
    assert 0.0003 < x.std() < 0.0008 and abs(x.mean() - 1.0) < 0.0002


@pytest.mark.parametrize("rate", [100.0, 300.0])
def test_frame_rate_up_to_300_hz(rate: float) -> None:
    out = frames(SimMocap(["cf1"], MocapParams(rate_hz=rate, latency_s=0.0)), 1.0, truth_hz=1000.0)
    assert abs(len(out) - rate) <= 2


def test_dropouts_come_in_bursts_and_are_seeded() -> None:
    params = MocapParams(dropout_prob=0.05, dropout_burst=5, seed=3, latency_s=0.0)
    a, b = SimMocap(["cf1", "cf2"], params), SimMocap(["cf1", "cf2"], params)
    fa, fb = frames(a, 5.0), frames(b, 5.0)
    assert fa == fb  # same seed, same frames, same noise
    seen = np.array([any(d == "cf1" for d, _ in frame) for _, _, frame in fa])
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[1], seen.astype(int), [1]]))))[::2]
    assert a.dropped > 0 and (runs % 5 == 0).all()  # missing runs are whole bursts (possibly back to back)
    assert frames(SimMocap(["cf1", "cf2"], MocapParams(dropout_prob=0.05, dropout_burst=5, seed=4)), 5.0) != fa


def test_bad_effects_are_refused() -> None:
    with pytest.raises(ValueError):
        MocapParams(rate_hz=0)
    with pytest.raises(ValueError):
        MocapParams(dropout_prob=1.5)


def test_a_drone_whose_mocap_stops_lands(router: str, gate_path) -> None:
    procs = ProcessGroup()
    common = ["--connect", router, "--scenario", str(gate_path)]
    procs.start("radio", [sys.executable, "-m", "services.radio_bridge", *common])
    procs.start("mocap-a", [sys.executable, "-m", "services.mocap_bridge", *common, "--drones", "cf1,cf2,cf3"])
    lost = procs.start("mocap-b", [sys.executable, "-m", "services.mocap_bridge", *common, "--drones", "cf4"])
    try:
        with open_session(router) as session:
            live = Liveliness(session)
            for key in ("radio/main", "mocap/cf1_to_cf3", "mocap/cf4"):
                assert live.wait(f"swarm/alive/{key}"), key
            status: dict[str, m.DroneStatus] = {}
            changed = threading.Event()

            def on_status(sample) -> None:
                msg = m.decode(m.DroneStatus, sample.payload.to_bytes())
                status[str(sample.key_expr).split("/")[2]] = msg
                changed.set()

            sub = session.declare_subscriber("swarm/drone/*/status", on_status)
            session.put("swarm/cmd", m.encode(m.Command(stamp_ns=time.time_ns(), seq=0, command="takeoff",
                                                         drones=())))
            flying = lambda d: status.get(d) is not None and status[d].state == "flying"  # noqa: E731
            assert wait_until(lambda: all(flying(d) for d in ("cf1", "cf2", "cf3", "cf4")), 15, changed)
            lost.proc.terminate()
            assert wait_until(lambda: status["cf4"].state in ("landing", "landed"), 5, changed)
            assert status["cf4"].reason.startswith("safety: mocap lost")
            assert wait_until(lambda: status["cf4"].state == "landed", 10, changed)
            assert all(flying(d) for d in ("cf1", "cf2", "cf3"))
            sub.undeclare()
    finally:
        procs.stop()


def test_the_tracker_sorts_rows_refuses_what_no_message_may_carry_and_reports_each_vanishing_once() -> None:
    from services.mocap_bridge.core import Tracker
    from services.mocap_bridge.source import Frame

    tracker = Tracker(["cf1", "cf2"], ["pole1"])
    ns = 1_000_000_000
    frame = Frame.of(ns, ("pole1", "stranger", "cf2", "cf1"), np.array([[1.0, 0, 0], [9, 9, 9], [0, 2, 1], [0, 1, 1]]))
    first = tracker.sort(frame)
    assert first.drone_ids == ("cf2", "cf1") and first.positions.tolist() == [[0, 2, 1], [0, 1, 1]]
    assert [name for name, _ in first.poles] == ["pole1"] and first.refused == () and first.back == ()
    assert not first.positions.flags.writeable  # goes into a message as it is
    glitch = Frame.of(ns + 10_000_000, ("cf1", "cf2"), np.array([[np.nan, 0, 1], [0, 2, 1]]))
    second = tracker.sort(glitch)
    assert second.drone_ids == ("cf2",) and second.refused == ("cf1",)
    assert tracker.newly_vanished(ns + 50_000_000) is None  # 40 ms unseen: not yet
    gone = tracker.newly_vanished(ns + 200_000_000)
    assert gone is not None and set(gone.names) == {"cf1", "cf2", "pole1"}
    assert tracker.newly_vanished(ns + 300_000_000) is None  # said once
    states, rates, ages = tracker.body_states(ns + 300_000_000)
    assert states == ("vanished", "vanished", "vanished") and rates == (1.0, 2.0, 1.0)
    assert ages == (0.3, 0.29, 0.3)
    back = tracker.sort(Frame.of(ns + 400_000_000, ("cf1",), np.array([[0.0, 1, 1]])))
    assert back.back == ("cf1",) and tracker.body_states(ns + 400_000_000)[0] == ("tracked", "vanished", "vanished")
