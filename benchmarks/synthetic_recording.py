"""A recording of the shape a lab's long flight has, written directly (no flight): for the review's
hour-long figures (docs/speed.md, "Looking back on a flight").

    .venv/bin/python benchmarks/synthetic_recording.py --drones 50 --seconds 3600 OUT.mcap
    .venv/bin/python benchmarks/bench_review.py --recording OUT.mcap

Mocap frames and setpoint batches at 100 Hz (every drone drifting along a straight line), each drone's
status at 1 Hz, the benchmark's scenario stored in it as the recorder stores it. About 5 s per 10 minutes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared import messages as m  # noqa: E402
from shared.keys import Keys  # noqa: E402
from shared.mcap_reader import scenario_metadata  # noqa: E402
from shared.mcap_writer import McapRecorder  # noqa: E402
from swarmpath.bench.live import bench_scenario  # noqa: E402

RATE_HZ = 100
STATUS_EVERY = 100
"""A status per drone every this many frames (1 Hz)."""
START_NS = 1_800_000_000_000_000_000
DRIFT_M = 0.01
"""Each drone moves this far along x, y and z per frame [m]."""


def write(out: Path, drones: int, seconds: float) -> None:
    keys = Keys("swarm")
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Path(tmp) / f"synthetic-{drones}.yaml"
        scenario.write_text(yaml.safe_dump(bench_scenario(drones, seconds)))
        recorder = McapRecorder(out, keys, metadata=scenario_metadata(str(scenario), keys.ns))
    ids = tuple(f"cf{i + 1}" for i in range(drones))
    start = np.random.default_rng(0).uniform(0, 10, (drones, 3))
    level = np.tile([0.0, 0.0, 0.0, 1.0], (drones, 1))
    for k in range(int(seconds * RATE_HZ)):
        stamp = START_NS + k * 1_000_000_000 // RATE_HZ
        positions = start + DRIFT_M * k
        frame = m.MocapFrame(stamp_ns=stamp, seq=k, ids=ids, positions=positions, orientations=level)
        recorder.write(keys.mocap_frame("main"), m.encode(frame), stamp + 2_000_000)
        batch = m.SetpointBatch(stamp_ns=stamp, seq=k, ids=ids, positions=positions,
                                velocities=np.zeros((drones, 3)), yaws=np.zeros(drones))
        recorder.write(keys.setpoint_batch("main"), m.encode(batch), stamp + 3_000_000)
        if k % STATUS_EVERY == 0:
            for drone in ids:
                status = m.DroneStatus(stamp_ns=stamp, seq=k // STATUS_EVERY, state=m.DroneState.FLYING,
                                       battery_v=4.0, link_quality=1.0, link_latency_s=0.0, reason="")
                recorder.write(keys.status(drone), m.encode(status), stamp + 4_000_000)
    recorder.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--drones", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=3600.0)
    args = parser.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out} exists: pick another name")
    write(args.out, args.drones, args.seconds)
    print(f"{args.out}: {args.drones} drones, {args.seconds:.0f} s, {args.out.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
