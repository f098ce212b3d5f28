"""How long each step of bringing real drones up takes (docs/hardware.md): connect (its log and parameter
tables from cflib's cache or downloaded), the fleet file's parameters written and read back, the first status
reading, the estimator reset, and all ready.

    .venv/bin/python benchmarks/bench_ready.py [--drones 1,4,8] [--params FILE.yaml] [--runs 1]

For each count, the radio bridge's cflib backend (the code a flight runs) on one fake Crazyradio PA through
unmodified cflib to fake Crazyflies (tests/support/radio_fleet.py: a dongle's real costs, each log block's first
packet a period after it starts), fed mocap poses at 100 Hz until every drone is ready; first with an empty
table cache, then with the one it left. Prints the bridge's own ready line for each.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from swarmpath.bench.live import bench_scenario  # noqa: E402
from swarmpath.live.processes import ProcessGroup, free_port  # noqa: E402
from swarmpath.live.router import READY_LINE  # noqa: E402
from tests.support.radio_fleet import RadioFleet  # noqa: E402

BRING_UP = """
import logging, sys, time
import numpy as np
from services.radio_bridge.backend import BackendOptions
from services.radio_bridge.cflib_backend import make_cflib_backend
from services.radio_bridge.cflib_link import ready_summary
from shared.scenario import load_scenario
logging.basicConfig(level=logging.WARNING)
scenario = load_scenario(sys.argv[1])
backend = make_cflib_backend(scenario, BackendOptions(crazyflies=sys.argv[2]))
slots = np.array(scenario.start_slots(), dtype=float)
quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (len(slots), 1))
deadline = time.monotonic() + 30
while backend.not_ready() and time.monotonic() < deadline:
    backend.forward_poses(np.arange(len(slots)), slots, quaternions)
    time.sleep(0.01)
print(ready_summary(backend.links), flush=True)
backend.close()
"""


def with_params(fleet: Path, params: Path | None) -> None:
    """The fleet file with ``params``' ``all.firmware_params`` (Crazyswarm2's shipped 15, say)."""
    if params is None:
        return
    data = yaml.safe_load(fleet.read_text())
    data.setdefault("all", {})["firmware_params"] = yaml.safe_load(params.read_text())["all"]["firmware_params"]
    fleet.write_text(yaml.safe_dump(data))


def bring_up(count: int, params: Path | None, caches: Path, router: str, tmp: Path) -> str:
    scenario = tmp / f"ready-{count}.yaml"
    scenario.write_text(yaml.safe_dump(bench_scenario(count, 6.0)))
    fleet = RadioFleet(tmp, router, scenario, 1)
    with_params(fleet.file, params)
    env = {**os.environ, **fleet.env, "XDG_CACHE_HOME": str(caches)}
    try:
        result = subprocess.run([sys.executable, "-c", BRING_UP, str(scenario), str(fleet.file)], cwd=ROOT,
                                capture_output=True, text=True, timeout=90, env=env)
    finally:
        fleet.report()
    return result.stdout.strip() or result.stderr.strip().splitlines()[-1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", default="1,4,8", help="drone counts on one dongle (default %(default)s)")
    parser.add_argument("--params", type=Path, default=ROOT / "tests" / "fleets" / "crazyswarm2_shipped_params.yaml",
                        help="a fleet file whose all.firmware_params every drone gets (default: Crazyswarm2's 15)")
    parser.add_argument("--runs", type=int, default=1, help="runs of each (default %(default)s)")
    args = parser.parse_args()
    procs = ProcessGroup()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    child = procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", endpoint],
                        ready_prefix=READY_LINE)
    try:
        procs.wait_ready_line(child, 20)
        for count in (int(n) for n in args.drones.split(",")):
            for run in range(args.runs):
                with tempfile.TemporaryDirectory() as tmp:
                    caches = Path(tmp) / "cache"
                    for cache in ("empty cache", "warm cache"):
                        line = bring_up(count, args.params, caches, endpoint, Path(tmp))
                        print(f"{count} drone(s), run {run + 1}, {cache}: {line}", flush=True)
    finally:
        procs.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
