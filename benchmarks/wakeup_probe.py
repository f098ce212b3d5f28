"""How late a thread wakes on this machine (prints figures): sleeps 5 ms in a loop and reports the oversleep.

    .venv/bin/python benchmarks/wakeup_probe.py SECONDS [rt]

``rt``: first moves itself to SCHED_RR 40, above every SwarmPath service (needs the privilege). Also prints
the machine's CPU time meanwhile from /proc/stat, the stolen share (the hypervisor running others) among it.
docs/speed.md, "Where the time goes when the workstation is busy", quotes it.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from swarmpath.bench.load_campaign import STEAL, cpu_times

PROBE_PRIORITY = 40
SLEEP_S = 0.005
USER, NICE, SYSTEM, IDLE, IRQ, SOFTIRQ = 0, 1, 2, 3, 5, 6
"""/proc/stat's columns."""


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    realtime = len(sys.argv) > 2 and sys.argv[2] == "rt"
    if realtime:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(PROBE_PRIORITY))
    before, late = cpu_times(), []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.monotonic()
        time.sleep(SLEEP_S)
        late.append(time.monotonic() - t - SLEEP_S)
    spent = [b - a for a, b in zip(before, cpu_times(), strict=True)]
    ms = np.array(late) * 1e3
    per_s = lambda *cols: sum(spent[c] for c in cols) / seconds  # noqa: E731
    print(f"{'SCHED_RR ' + str(PROBE_PRIORITY) if realtime else 'normal'}: oversleep p50 {np.percentile(ms, 50):.2f} "
          f"p99 {np.percentile(ms, 99):.2f} max {ms.max():.1f} ms ({(ms > 20).sum()} of {len(ms)} over 20 ms); "
          f"CPU ticks/s: user {per_s(USER, NICE):.0f}, system {per_s(SYSTEM, IRQ, SOFTIRQ):.0f}, "
          f"idle {per_s(IDLE):.0f}, stolen {per_s(STEAL):.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
