"""A Zenoh session run inside a network namespace for the multi-host test (the test process itself stays in
the host's namespace, where no address of the test's lab exists).

    python -m tests.support.netns_probe count CONFIG KEY SECONDS     print how many samples KEY brought, as JSON
    python -m tests.support.netns_probe put CONFIG KEY N             publish N valid setpoints (or poses, frames) on KEY
    python -m tests.support.netns_probe states CONFIG SECONDS N STATE
                                print each drone's last status, as JSON, once N drones were heard in STATE
                                (or SECONDS passed)

``count`` prints ``listening`` once its subscriber is declared (a ready line), then its count.
"""

from __future__ import annotations

import json
import sys
import threading
import time

import zenoh

from shared import messages as m
from shared.zenoh_config import zenoh_config


def _message(key: str, seq: int) -> bytes:
    now = time.time_ns()
    if key.endswith("/pose"):
        return m.encode(m.Pose(stamp_ns=now, seq=seq, position=(0.0, 0.0, 0.0), orientation=m.IDENTITY_QUATERNION))
    if key.endswith("/frame"):
        return m.encode(m.MocapFrame(stamp_ns=now, seq=seq, ids=("cf1",), positions=((0.0, 0.0, 0.0),),
                                     orientations=(m.IDENTITY_QUATERNION,)))
    return m.encode(m.Setpoint(stamp_ns=now, seq=seq, position=(-3.6, 1.5, 1.0), velocity=(0.0, 0.0, 0.0), yaw=0.0))


def main(argv: list[str]) -> int:
    command, config = argv[0], argv[1]
    with zenoh.open(zenoh_config(config_file=config)) as session:
        if command == "count":
            key, seconds = argv[2], float(argv[3])
            count = [0]
            lock = threading.Lock()

            def seen(_sample: zenoh.Sample) -> None:
                with lock:
                    count[0] += 1

            sub = session.declare_subscriber(key, seen)
            print("listening", flush=True)
            time.sleep(seconds)  # the listening window the test asked for: counting, not waiting for readiness
            sub.undeclare()
            print(json.dumps({"count": count[0]}), flush=True)
        elif command == "put":
            key, n = argv[2], int(argv[3])
            publisher = session.declare_publisher(key)
            for seq in range(n):
                publisher.put(_message(key, seq))
                time.sleep(0.005)
            publisher.undeclare()
        elif command == "states":
            seconds, wanted, until = float(argv[2]), int(argv[3]), argv[4]
            states: dict[str, str] = {}
            heard_all = threading.Event()

            def status(sample: zenoh.Sample) -> None:
                msg = m.decode(m.DroneStatus, sample.payload.to_bytes())
                states[str(sample.key_expr).split("/")[2]] = f"{msg.state}: {msg.reason}"
                if sum(s.startswith(until) for s in states.values()) >= wanted:
                    heard_all.set()

            sub = session.declare_subscriber("swarm/drone/*/status", status)
            heard_all.wait(seconds)  # a reconnecting bridge, its drones coming down: waited on, up to SECONDS
            sub.undeclare()
            print(json.dumps(states), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
