"""Regenerate docs/results.md and its figures from the SwarmPath commands.

    .venv/bin/python docs/make_results.py

Tables I-III come from ``swarmpath sweep --json``, the per-scenario comparison and the pictures
from ``swarmpath experiment --json --plot``, the 100-forest success rates from the same offline
cores in one batch (``swarmpath.offline.OfflineBatch``, what ``sweep`` uses).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from swarmpath.forest import forest_scenario  # noqa: E402
from swarmpath.offline import OfflineBatch  # noqa: E402

FIGURES = ROOT / "docs" / "figures"
PAPER_TABLES = {  # per-drone trajectory length [m], the paper's Tables I-III (4 drones, ranges as printed)
    "impedance.damping=12.5,12.6,12.7,12.8": ("d [N s/m]", ["8.5", "8.5", "8.6", "28-31"]),
    "impedance.stiffness=20.8,21,28,29": ("k [N/m]", ["8.5", "8.5", "8.7", "9.8-10.6"]),
    "impedance.mass=1.8,1.9,2.0,2.1": ("m [kg]", ["27-30", "8.5", "8.5", "8.5"]),
}
PAPER_TABLE_IV = {"apf": [2.75, 1.74, 2.31], "swarmpath": [1.21, 1.10, 1.45]}


def swarmpath(*args: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "swarmpath", *args], cwd=ROOT, capture_output=True, text=True)
    if out.returncode not in (0, 1):
        raise SystemExit(f"swarmpath {' '.join(args)} failed: {out.stderr}")
    return json.loads(out.stdout)


def tables_1_to_3(lines: list[str]) -> None:
    lines += ["## Tables I-III: impedance parameters (gate scenario)", "",
              "Per-drone path length [m] from `start` to `land`, one column per value; the paper's row below ours.",
              ""]
    for grid, (label, paper) in PAPER_TABLES.items():
        out = swarmpath("sweep", "scenarios/gate.yaml", "--set", grid, "--json")
        values = grid.split("=")[1].split(",")
        lines += [f"`swarmpath sweep scenarios/gate.yaml --set {grid}`", "",
                  "| " + label + " | " + " | ".join(values) + " |", "|---" * (len(values) + 1) + "|"]
        for drone in out["results"][0]["drones"]:
            lines.append(f"| {drone} | " + " | ".join(f"{r['drones'][drone]['path_length_m']:.2f}"
                                                     for r in out["results"]) + " |")
        lines.append("| paper (every drone) | " + " | ".join(paper) + " |")
        spread = max(
            (max(r["drones"][d]["path_length_m"] for r in out["results"])
             / min(r["drones"][d]["path_length_m"] for r in out["results"]) - 1) for d in out["results"][0]["drones"])
        lines += ["", f"Largest variation of a drone's path length across the four values: {spread:.2%}.", ""]


def comparison(lines: list[str]) -> None:
    lines += ["## SwarmPath against conventional APF (paper scenarios)", "",
              "`swarmpath experiment SCENARIO --method swarmpath|apf --json`. Completion: from `start` until "
              "every drone is within 0.2 m of its goal slot.", "",
              "| scenario | method | reached | collisions | completion [s] | largest pair distance [m] | "
              "least clearance [m] |", "|---|---|---|---|---|---|---|"]
    for name in ("gate", "obstacles", "gate_and_obstacles", "cluttered"):
        for method in ("swarmpath", "apf"):
            s = swarmpath("experiment", f"scenarios/{name}.yaml", "--method", method, "--json",
                          "--plot", str(FIGURES / f"{name}-{method}.png"))
            pair = max(p["max_distance_m"] for p in s["pairs"].values())
            clearance = min(d["min_obstacle_clearance_m"] for d in s["drones"].values())
            lines.append(f"| {name} | {method} | {s['reached_goal']} | {s['collisions']} | "
                         f"{s['completion_time_s']} | {pair:.2f} | {clearance:.3f} |")
    lines += ["", "### Table IV: largest distance of drone 2 from drones 1, 3, 4 (cluttered scenario)", "",
              "| method | cf2-cf1 | cf2-cf3 | cf2-cf4 | paper |", "|---|---|---|---|---|"]
    for method in ("apf", "swarmpath"):
        s = swarmpath("experiment", "scenarios/cluttered.yaml", "--method", method, "--json")
        pairs = s["pairs"]
        row = [pairs[key]["max_distance_m"] for key in ("cf1-cf2", "cf2-cf3", "cf2-cf4")]
        lines.append(f"| {method} | " + " | ".join(f"{v:.2f}" for v in row) + " | "
                     + " / ".join(f"{v:.2f}" for v in PAPER_TABLE_IV[method]) + " |")
    lines.append("")


def forests(lines: list[str]) -> None:
    scenarios = [forest_scenario(seed, 6 + seed % 5) for seed in range(100)]
    rows = {}
    for method in ("swarmpath", "apf"):
        results = [r.summary for r in OfflineBatch(scenarios, method).run()]
        ok = [s["reached_goal"] and s["collisions"] == 0 for s in results]
        times = [s["completion_time_s"] for s in results if s["completion_time_s"] is not None]
        pairs = [max(p["max_distance_m"] for p in s["pairs"].values()) for s in results]
        rows[method] = (sum(ok), sum(s["reached_goal"] for s in results), sum(s["collisions"] > 0 for s in results),
                        float(np.mean(times)), float(np.max(pairs)), results)
    ours, theirs = rows["swarmpath"][5], rows["apf"][5]
    both = [(a["completion_time_s"], b["completion_time_s"]) for a, b in zip(ours, theirs, strict=True)
            if a["completion_time_s"] is not None and b["completion_time_s"] is not None]
    faster = sum(a < b for a, b in both)
    lines += ["## 100 random forests (6-10 poles, seeds 0-99)", "",
              "`swarmpath forest --seed N --obstacles 6+N%5` for N in 0..99, each flown offline by both methods.", "",
              "| method | success (goal, no collision) | reached goal | runs with a collision | mean completion [s] | "
              "largest pair distance [m] |", "|---|---|---|---|---|---|"]
    for method, (success, reached, collided, mean_t, pair, _) in rows.items():
        lines.append(f"| {method} | {success}% | {reached}% | {collided} | {mean_t:.2f} | {pair:.2f} |")
    lines += ["", f"SwarmPath finished sooner than conventional APF in {faster} of the {len(both)} forests both "
              f"completed; mean completion {rows['swarmpath'][3]:.2f} s against {rows['apf'][3]:.2f} s.", ""]
    subprocess.run([sys.executable, "-m", "swarmpath", "forest", "--seed", "1", "--obstacles", "7", "--out",
                    str(FIGURES / "forest-s1-k7.yaml")], cwd=ROOT, check=True)
    for method in ("swarmpath", "apf"):
        swarmpath("experiment", str(FIGURES / "forest-s1-k7.yaml"), "--method", method, "--json",
                  "--plot", str(FIGURES / f"forest-s1-k7-{method}.png"))


def main() -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    lines = ["# Results", "", "Generated by `.venv/bin/python docs/make_results.py`; every number below comes "
             "from the commands it names, on the offline runner (virtual clock, deterministic).", ""]
    tables_1_to_3(lines)
    comparison(lines)
    forests(lines)
    lines += ["## Pictures", ""]
    for name in ("gate", "cluttered", "forest-s1-k7"):
        lines.append(f"![{name}, SwarmPath](figures/{name}-swarmpath.png) ![{name}, APF](figures/{name}-apf.png)")
    lines.append("")
    (ROOT / "docs" / "results.md").write_text("\n".join(lines) + "\n" + DISCUSSION)


DISCUSSION = """
## Reading these numbers

**No blow-up.** The paper's Tables I-III show trajectories of 27-31 m at d = 12.8 or m = 1.8 where
the rest are about 8.5 m. A mass-spring-damper with positive m, d, k has both poles in the open
left half-plane, so it cannot go unstable in continuous time: those rows are a discretisation
artefact. The authors' public simulation integrates with the wall-clock time between animation
frames and does not carry its state across steps correctly; an explicit scheme is
also only conditionally stable (forward Euler needs dt < 2/|lambda| for each pole). SwarmPath
discretises the link exactly (zero-order hold: one matrix exponential of the augmented system per
step length), whose discrete poles exp(lambda dt) lie inside the unit circle for *every* dt > 0, so
every row of the tables gives the same well-behaved trajectories (variation above).

**Against conventional APF.** Our conventional-APF baseline gives each drone its own field from its
start slot to its goal slot, with the scenario's k_att, k_rep, r_apf and speed, on the same simulated
drones. With these parameters the drones' APF lets them brush past poles: it collides in the
cluttered scenario and in the forest runs counted above, which SwarmPath never does. It does not,
however, lose much time: each drone slides round poles at the same speed, so completion times are
close, and the formation, rarely disturbed, stays about as compact. The paper's 30% time saving and
its Table IV spread (2.75 m) come from its conventional-APF drones oscillating in local minima and
going round obstacles on different sides; our baseline reproduces that less strongly. We report the
numbers as measured.

**Beyond the paper.** The leader escapes APF local minima (a stall or oscillation triggers a
tangential field for 3 s), drones keep between 0.25 m and 1.45 m from each other, obstacle links are
real impedance links whose deflection grows with the drone's average speed, and poles can move
(`{ns}/obstacle/{name}/pose`).
"""


if __name__ == "__main__":
    main()
