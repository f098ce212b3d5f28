"""Where the flight stack's time goes beside a load, from the kernel's own accounting (prints figures).

    .venv/bin/python benchmarks/where_time_goes.py [--load pages|busy|sweep|disk|none] [--realtime auto|off]

Flies the gate once (swarmpath/bench/load_campaign.py) and, while it flies, reads every service's threads'
``/proc/PID/task/TID/schedstat`` (time on the CPU, time waiting on the run queue, time slices) and the major
page faults in ``/proc/PID/stat``, and the machine's stolen time in ``/proc/stat``. Prints per service its CPU
[cores], its threads' run-queue wait [ms per second of flight] and major faults (pages read back from disk),
then the flight's own timing. docs/speed.md, "Where the time goes when the workstation is busy", quotes it.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from swarmpath.bench.load_campaign import LOADS, Flight, fly_beside

SAMPLE_PERIOD_S = 0.5
SERVICES = {"services.radio_bridge": "radio", "services.mocap_bridge": "mocap", "services.follower": "follower",
            "services.planner": "planner", "services.dashboard": "dashboard", "router": "router"}


def service_of(pid: str) -> str | None:
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    words = [a.decode(errors="replace") for a in argv]
    if "-m" not in words:
        return None
    module = words[words.index("-m") + 1]
    if module == "swarmpath" and "router" in words:
        return "router"
    return SERVICES.get(module)


def sample() -> dict[str, tuple[int, int, int]]:
    """Per service (summed over its processes and threads): CPU [ns], run-queue wait [ns], major faults."""
    out: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0, 0])
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        name = service_of(pid)
        if name is None:
            continue
        try:
            for tid in os.listdir(f"/proc/{pid}/task"):
                cpu, wait, _ = (int(x) for x in Path(f"/proc/{pid}/task/{tid}/schedstat").read_text().split())
                out[name][0] += cpu
                out[name][1] += wait
            out[name][2] += int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[9])
        except (OSError, ValueError):
            continue
    return {k: (v[0], v[1], v[2]) for k, v in out.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--load", choices=LOADS, default="pages")
    parser.add_argument("--realtime", choices=("auto", "off"), default="auto")
    args = parser.parse_args()
    result: list[Flight] = []
    flying = threading.Thread(target=lambda: result.append(fly_beside(args.load, args.realtime)))
    flying.start()
    first: dict[str, tuple[int, int, int]] = {}
    last: dict[str, tuple[int, int, int]] = {}
    started = time.monotonic()
    while flying.is_alive():  # the last sample of each service before its processes ended
        now = sample()
        for name, figures in now.items():
            first.setdefault(name, figures)
            last[name] = figures
        time.sleep(SAMPLE_PERIOD_S)
    seconds = time.monotonic() - started
    flight = result[0]
    print(f"load {args.load}, --realtime {args.realtime}: exit {flight.code}, {flight.safety_events} safety "
          f"event(s), {flight.steal:.0%} of the CPU stolen by the hypervisor, timing {flight.timing}")
    print("| service | CPU [cores] | run-queue wait [ms/s] | major faults |\n|---|---|---|---|")
    for name in sorted(last, key=lambda n: -(last[n][1] - first[n][1])):
        cpu, wait, faults = (b - a for a, b in zip(first[name], last[name], strict=True))
        print(f"| {name} | {cpu / 1e9 / seconds:.2f} | {wait / 1e6 / seconds:.1f} | {faults} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
