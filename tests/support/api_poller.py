"""The three-pages test's API poller, a process of its own (as a lab's script would be: its own session, its
own scheduling group, so a busy test process does not make it poll less often).

    python -m tests.support.api_poller PORT PERIOD_S

Polls ``/api/swarm`` every PERIOD_S (or as soon as the last answer came, if it came later); prints ``flying``
once a drone is up, and at the end (every drone down again, or the dashboard gone) one JSON line: every drone's
pose age of every poll while any was up, how long that was [s] and the median answer's time [s].
"""

from __future__ import annotations

import json
import sys
import time
import urllib.request


def main(argv: list[str]) -> int:
    port, period_s = int(argv[0]), float(argv[1])
    ages: list[float] = []
    polls, flown, flying_s, took_s = 0, False, 0.0, []
    next_s = time.monotonic()
    while True:
        # on a schedule, not a period after the last answer: a slow answer costs that poll only
        next_s = max(next_s + period_s, time.monotonic())
        time.sleep(max(0.0, next_s - time.monotonic()))
        asked_s = time.monotonic()
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/swarm", timeout=5) as r:
                drones = json.load(r)["drones"].values()
        except OSError:  # the run stops its dashboard once the drones are down
            break
        if {d.get("status", {}).get("state") for d in drones} - {"landed", None}:
            if not flown:
                print("flying", flush=True)
                first_s = asked_s
            flown = True
            polls += 1
            flying_s = asked_s - first_s
            took_s.append(time.monotonic() - asked_s)
            ages.extend(d["pose_age_s"] for d in drones if "pose_age_s" in d)
        elif flown:
            break
    took_s.sort()
    print(json.dumps({"polls": polls, "ages": ages, "flying_s": flying_s,
                      "answer_p50_s": took_s[len(took_s) // 2] if took_s else 0.0}), flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
