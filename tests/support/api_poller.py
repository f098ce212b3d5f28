"""The three-pages test's API poller, a process of its own (as a lab's script would be: its own session, its
own scheduling group, so a busy test process does not make it poll less often).

    python -m tests.support.api_poller PORT PERIOD_S

Polls ``/api/swarm`` every PERIOD_S; prints ``flying`` once a drone is up, and at the end (every drone down
again, or the dashboard gone) one JSON line: every drone's pose age of every poll while any was up.
"""

from __future__ import annotations

import json
import sys
import time
import urllib.request


def main(argv: list[str]) -> int:
    port, period_s = int(argv[0]), float(argv[1])
    ages: list[float] = []
    polls, flown = 0, False
    while True:
        time.sleep(period_s)
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/swarm", timeout=5) as r:
                drones = json.load(r)["drones"].values()
        except OSError:  # the run stops its dashboard once the drones are down
            break
        if {d.get("status", {}).get("state") for d in drones} - {"landed", None}:
            if not flown:
                print("flying", flush=True)
            flown = True
            polls += 1
            ages.extend(d["pose_age_s"] for d in drones if "pose_age_s" in d)
        elif flown:
            break
    print(json.dumps({"polls": polls, "ages": ages}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
