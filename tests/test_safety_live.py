"""Finding 1 as it was demonstrated: real radio and mocap bridges over a real router, a hostile setpoint
stream with a 50 m/s velocity feed-forward. The drone must stay in the arena and the event be reported."""

from __future__ import annotations

import sys
import threading
import time

from shared import messages as m
from shared.scenario import load_scenario
from swarmpath.live.processes import ProcessGroup
from tests.conftest import SCENARIOS
from tests.support.zenoh_helpers import Liveliness, open_session, wait_until


def test_a_50_m_per_s_feed_forward_does_not_fly_a_live_drone_out_of_the_arena(router: str) -> None:
    gate = SCENARIOS / "gate.yaml"
    scenario = load_scenario(gate)
    hi_x = scenario.arena.max[0]
    procs = ProcessGroup()
    common = ["--connect", router, "--scenario", str(gate)]
    procs.start("radio", [sys.executable, "-m", "services.radio_bridge", *common])
    procs.start("mocap", [sys.executable, "-m", "services.mocap_bridge", *common])
    truth: list[m.SimTruth] = []
    status: dict[str, m.DroneStatus] = {}
    changed = threading.Event()
    try:
        with open_session(router) as session:
            live = Liveliness(session)
            assert live.wait("swarm/alive/radio/main") and live.wait("swarm/alive/mocap/main")

            def on_status(sample) -> None:
                status[str(sample.key_expr).split("/")[2]] = m.decode(m.DroneStatus, sample.payload.to_bytes())
                changed.set()

            subs = [session.declare_subscriber("swarm/sim/truth", lambda s: truth.append(
                        m.decode(m.SimTruth, s.payload.to_bytes()))),
                    session.declare_subscriber("swarm/drone/*/status", on_status)]
            session.put("swarm/cmd", m.encode(m.Command(stamp_ns=time.time_ns(), seq=0, command="takeoff",
                                                         drones=("cf1",))))
            assert wait_until(lambda: status.get("cf1") is not None and status["cf1"].state == "flying", 15, changed)
            hover = tuple(truth[-1].positions[0].tolist())
            pub = session.declare_publisher("swarm/drone/cf1/setpoint")
            deadline = time.monotonic() + 4.0
            seq = 0
            while time.monotonic() < deadline:  # the attack: position where it is, velocity 50 m/s toward +x
                pub.put(m.encode(m.Setpoint(stamp_ns=time.time_ns(), seq=seq, position=hover,
                                            velocity=(50.0, 0.0, 0.0), yaw=0.0)))
                seq += 1
                time.sleep(0.01)
            furthest = max(t.positions[0][0] for t in truth)
            reasons = status["cf1"].reason
            pub.undeclare()
            for sub in subs:
                sub.undeclare()
    finally:
        procs.stop()
    assert furthest <= hi_x, f"cf1 flew to x = {furthest:.2f} m; the arena ends at {hi_x} m"
    assert furthest - hover[0] < 1.0, f"the feed-forward moved cf1 {furthest - hover[0]:.2f} m"
    assert "velocity capped" in reasons or "edge removed" in reasons, reasons
