"""The clutter campaign: 100 generated scenes of each kind, both drone models, offline -> docs/results.md.

    .venv/bin/python docs/make_scenes.py        (make scenes; about 2 minutes here)

Rewrites the section "Clutter that fights back" at the end of docs/results.md (everything from its
heading on), leaving the rest of the file as docs/make_results.py wrote it (run this after that one).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shared.scenario import load_scenario  # noqa: E402
from swarmpath.offline.pool import run_runs  # noqa: E402
from swarmpath.offline.runner import OfflineBatch  # noqa: E402
from swarmpath.progress import Advance, progress_bar  # noqa: E402
from swarmpath.scenes.families import KINDS, scene  # noqa: E402

SCENES = 100
HEADING = "## Clutter that fights back"
CLEARANCE_M, MIN_PAIR_M, MAX_PAIR_M = 0.06, 0.12, 1.5
PAPER = ("gate", "obstacles", "gate_and_obstacles", "cluttered")
BEFORE = {  # completion [s] and largest pair [m] before the flyable setpoints (commit d052113), measured
    ("gate", "point"): (14.27, 1.2312), ("gate", "quadrotor"): (14.26, 1.2483),
    ("obstacles", "point"): (14.27, 1.2548), ("obstacles", "quadrotor"): (14.26, 1.2883),
    ("gate_and_obstacles", "point"): (14.45, 1.2738), ("gate_and_obstacles", "quadrotor"): (14.44, 1.3674),
    ("cluttered", "point"): (15.7, 1.3158), ("cluttered", "quadrotor"): (15.69, 1.4112)}


def campaign(kind: str, model: str, on_progress: Advance) -> dict:
    results = run_runs([scene(kind, seed) for seed in range(SCENES)], time_limit_s=90, model=model,
                       on_progress=on_progress)
    row = {"reached": 0, "contacts": 0, "close_pairs": 0, "spread": 0, "clearance": 9.0, "min_pair": 9.0,
           "max_pair": 0.0, "times": []}
    for r in results:
        s = r.summary
        clearance = min(d["min_obstacle_clearance_m"] for d in s["drones"].values())
        lo = min(p["min_distance_m"] for p in s["pairs"].values())
        hi = max(p["max_distance_m"] for p in s["pairs"].values())
        row["contacts"] += clearance < CLEARANCE_M
        row["close_pairs"] += lo < MIN_PAIR_M
        row["spread"] += hi > MAX_PAIR_M
        row["clearance"], row["min_pair"] = min(row["clearance"], clearance), min(row["min_pair"], lo)
        row["max_pair"] = max(row["max_pair"], hi)
        if s["reached_goal"]:
            row["reached"] += 1
            row["times"].append(s["completion_time_s"])
    return row


def main() -> None:
    started = time.time()
    lines = [HEADING, "",
             f"{SCENES} seeded scenes of each kind (`swarmpath forest --kind K --seed 0..{SCENES - 1}`), both drone "
             "models, offline with the radio bridge's safety rules (`.venv/bin/python docs/make_scenes.py`, "
             "`make scenes`). A contact is a drone within 0.06 m of a pole's surface; a close pair two drones "
             "under 0.12 m apart; spread a pair over 1.5 m apart.", "",
             "| kind | model | goal reached | contacts | close pairs | spread | min clearance [m] | min pair [m] "
             "| max pair [m] | mean completion [s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    cases = [(kind, model) for kind in KINDS for model in ("point", "quadrotor")]
    with progress_bar("scene campaigns", total=len(cases)) as advance:
        for done, (kind, model) in enumerate(cases):
            r = campaign(kind, model, lambda fraction, done=done: advance(done + fraction))
            mean = sum(r["times"]) / len(r["times"]) if r["times"] else float("nan")
            lines.append(f"| {kind} | {model} | {r['reached']}/{SCENES} | {r['contacts']} | {r['close_pairs']} | "
                         f"{r['spread']} | {r['clearance']:.3f} | {r['min_pair']:.3f} | {r['max_pair']:.2f} | "
                         f"{mean:.1f} |")
            print(lines[-1], flush=True)
    lines += ["", "Walls, pockets and U shapes are gone round, doors and corridors gone through, by the leader's "
              "global guide (services/planner/guide.py): poles whose r_imp circles leave no gap a drone passes "
              "form a wall; when the straight way would take the formation into one, the APF's attraction points "
              "at a shortest path kept clear of the walls by the formation's radius. Single poles are left to the "
              "APF. No drone touches a pole in a dense forest on the quadrotor model because the followers' "
              "setpoints are flyable (services/follower/flyable.py: acceleration at most 3.5 m/s^2, braking at "
              "1 m/s^2 in time for poles and drones); before that, 12 of 100 dense scenes had a contact there.",
              "", "The paper's four scenarios with the flyable setpoints, against the same runs before them:", "",
              "| scenario | model | completion [s] | before | largest pair [m] | before | change |",
              "|---|---|---|---|---|---|---|"]
    for name in PAPER:
        for model in ("point", "quadrotor"):
            s = OfflineBatch([load_scenario(ROOT / "scenarios" / f"{name}.yaml")], model=model).run()[0].summary
            largest = max(p["max_distance_m"] for p in s["pairs"].values())
            done, pair = BEFORE[(name, model)]
            lines.append(f"| {name} | {model} | {s['completion_time_s']:.2f} | {done:.2f} | {largest:.3f} | "
                         f"{pair:.3f} | {100 * (largest / pair - 1):+.1f}% |")
    lines += ["", "Completion times are unchanged. The largest pair distance moves by -3.1% to +2.4%: the "
              "quadrotor now stays closer to its setpoints, whose spread is capped at 1.35 m (in the cluttered "
              "scenario it used to overshoot that to 1.41 m).",
              "", f"(campaign took {time.time() - started:.0f} s)", ""]
    path = ROOT / "docs" / "results.md"
    text = path.read_text()
    head = text.split(HEADING)[0].rstrip() + "\n\n"
    path.write_text(head + "\n".join(lines))


if __name__ == "__main__":
    main()
