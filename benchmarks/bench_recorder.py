"""Can the dashboard's recorder keep up with 50 drones at 100 Hz on every drone topic? (prints figures)

    .venv/bin/python benchmarks/bench_recorder.py [--drones 50] [--seconds 10]

Starts a router and a dashboard recording to a temporary file, then two publisher processes that
put pose, setpoint, status and link for every drone at 100 Hz (50 drones: 20,000 messages/s), and
reports what was sent, what the recording holds, and the drops the dashboard counted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shared.mcap_reader import read_records  # noqa: E402
from swarmpath.live.processes import ProcessGroup, free_port  # noqa: E402
from swarmpath.live.router import READY_LINE  # noqa: E402

PUBLISHER = r"""
import sys, time, zenoh
sys.path.insert(0, {root!r})
from shared import messages as m
from shared.zenoh_config import zenoh_config
drones, seconds, endpoint = {drones!r}, {seconds!r}, {endpoint!r}
P = (1.0, 2.0, 1.0)
Z = (0.0, 0.0, 0.0)
with zenoh.open(zenoh_config(connect=[endpoint])) as s:
    pubs = {{(d, t): s.declare_publisher(f"swarm/drone/{{d}}/{{t}}", congestion_control=zenoh.CongestionControl.BLOCK)
            for d in drones for t in ("pose", "setpoint", "status", "link")}}
    time.sleep(1.0)  # let the dashboard's subscription reach us (a benchmark, not a readiness wait)
    sent, start = 0, time.monotonic()
    for k in range(int(seconds * 100)):
        stamp = time.time_ns()
        for d in drones:
            pubs[(d, "pose")].put(m.encode(m.Pose(stamp_ns=stamp, seq=k, position=P, orientation=(*Z, 1.0))))
            pubs[(d, "setpoint")].put(m.encode(m.Setpoint(stamp_ns=stamp, seq=k, position=P, velocity=Z, yaw=0.0)))
            pubs[(d, "status")].put(m.encode(m.DroneStatus(stamp_ns=stamp, seq=k, state="flying", battery_v=4.0,
                                                           link_quality=1.0, link_latency_s=0.0, reason="")))
            pubs[(d, "link")].put(m.encode(m.Link(stamp_ns=stamp, seq=k, kind="leader", target="", offset=Z)))
            sent += 4
        delay = start + (k + 1) / 100 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print(sent, time.monotonic() - start)
"""


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--drones", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    ids = [f"cf{i + 1}" for i in range(args.drones)]
    halves = [ids[: len(ids) // 2], ids[len(ids) // 2:]]
    procs = ProcessGroup()
    with tempfile.TemporaryDirectory() as tmp:
        record = Path(tmp) / "bench.mcap"
        endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
        try:
            router = procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", endpoint],
                                 ready_prefix=READY_LINE)
            procs.wait_ready_line(router, 20)
            procs.start("dashboard", [sys.executable, "-m", "services.dashboard", "--connect", endpoint, "--port",
                                      str(port), "--record", str(record), "--log-level", "WARNING"])
            for _ in range(200):
                try:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=1)
                    break
                except OSError:
                    time.sleep(0.05)
            scripts = [PUBLISHER.format(root=str(ROOT), drones=h, seconds=args.seconds, endpoint=endpoint)
                       for h in halves]
            pubs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
                    for code in scripts]
            results = [p.communicate()[0].split() for p in pubs]
            time.sleep(1.0)
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=5) as r:
                health = json.load(r)
        finally:
            procs.stop()
        sent = sum(int(r[0]) for r in results)
        wall = max(float(r[1]) for r in results)
        recorded = sum(1 for r in read_records(record) if r.topic.startswith("swarm/drone/"))
        print(f"{args.drones} drones x 4 topics x 100 Hz: sent {sent} messages in {wall:.1f} s "
              f"({sent / wall:.0f}/s); recorded {recorded} ({100 * recorded / sent:.2f}%); "
              f"dashboard-counted drops {health['dropped_samples']}")


if __name__ == "__main__":
    main()
