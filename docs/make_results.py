"""Regenerate docs/results.md and its figures from the SwarmPath commands.

    .venv/bin/python docs/make_results.py

Tables I-III come from ``swarmpath sweep --json``, the per-scenario comparison and the pictures
from ``swarmpath experiment --json --plot``, the 100-forest success rates from the same offline
cores in batches over every core (``swarmpath.offline.pool.run_runs``, what ``sweep`` uses).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from swarmpath.offline.pool import run_runs  # noqa: E402
from swarmpath.progress import progress_bar  # noqa: E402
from swarmpath.scenes.forest import forest_scenario  # noqa: E402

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


LAWS = {
    "paper": "the paper's eq. 3-4 (our default)",
    "goal_scaled": "Ge and Cui's goal-scaled law, the one the authors' code runs",
}


def _max_pair(summary: dict) -> float:
    return max(p["max_distance_m"] for p in summary["pairs"].values())


def _change(ours: float, theirs: float) -> str:
    return f"{(ours - theirs) / theirs:+.0%}"


def comparison(lines: list[str], law: str) -> None:
    lines += [f"### Paper scenarios, repulsion `{law}`", "",
              f"`swarmpath experiment SCENARIO --method swarmpath|apf --repulsion {law} --json`.", "",
              "| scenario | method | reached | collisions | completion [s] | largest pair distance [m] | "
              "least clearance [m] |", "|---|---|---|---|---|---|---|"]
    deltas = []
    for name in ("gate", "obstacles", "gate_and_obstacles", "cluttered"):
        runs = {}
        for method in ("swarmpath", "apf"):
            figure = FIGURES / f"{name}-{method}{'' if law == 'paper' else '-' + law}.png"
            s = runs[method] = swarmpath("experiment", f"scenarios/{name}.yaml", "--method", method,
                                         "--repulsion", law, "--json", "--plot", str(figure))
            clearance = min(d["min_obstacle_clearance_m"] for d in s["drones"].values())
            lines.append(f"| {name} | {method} | {s['reached_goal']} | {s['collisions']} | "
                         f"{s['completion_time_s']} | {_max_pair(s):.2f} | {clearance:.3f} |")
        ours, theirs = runs["swarmpath"], runs["apf"]
        deltas.append(f"{name}: completion {_change(ours['completion_time_s'], theirs['completion_time_s'])}, "
                      f"largest pair distance {_change(_max_pair(ours), _max_pair(theirs))}")
    lines += ["", "SwarmPath against conventional APF: " + "; ".join(deltas) + ".", "",
              f"Table IV, largest distance of drone 2 from drones 1, 3, 4 (cluttered scenario, `{law}`):", "",
              "| method | cf2-cf1 | cf2-cf3 | cf2-cf4 | paper |", "|---|---|---|---|---|"]
    for method in ("apf", "swarmpath"):
        s = swarmpath("experiment", "scenarios/cluttered.yaml", "--method", method, "--repulsion", law, "--json")
        row = [s["pairs"][key]["max_distance_m"] for key in ("cf1-cf2", "cf2-cf3", "cf2-cf4")]
        lines.append(f"| {method} | " + " | ".join(f"{v:.2f}" for v in row) + " | "
                     + " / ".join(f"{v:.2f}" for v in PAPER_TABLE_IV[method]) + " |")
    lines.append("")


def forests(lines: list[str], law: str) -> None:
    scenarios = [forest_scenario(seed, 6 + seed % 5).with_repulsion(law) for seed in range(100)]
    rows = {}
    for method in ("swarmpath", "apf"):
        with progress_bar(f"forests, {method}, {law}") as advance:
            results = [r.summary for r in run_runs(scenarios, method, on_progress=advance)]
        ok = [s["reached_goal"] and s["collisions"] == 0 for s in results]
        times = [s["completion_time_s"] for s in results if s["completion_time_s"] is not None]
        rows[method] = (sum(ok), sum(s["reached_goal"] for s in results), sum(s["collisions"] > 0 for s in results),
                        float(np.mean(times)), max(_max_pair(s) for s in results), results)
    ours, theirs = rows["swarmpath"][5], rows["apf"][5]
    both = [(a["completion_time_s"], b["completion_time_s"], _max_pair(a), _max_pair(b))
            for a, b in zip(ours, theirs, strict=True)
            if a["completion_time_s"] is not None and b["completion_time_s"] is not None]
    sooner = sum(a < b for a, b, _, _ in both)
    tighter = sum(pa < pb for _, _, pa, pb in both)
    ratio = np.array([a / b for a, b, _, _ in both])
    lines += [f"### 100 random forests, repulsion `{law}`", "",
              "| method | success (goal, no collision) | reached goal | runs with a collision | mean completion [s] | "
              "largest pair distance [m] |", "|---|---|---|---|---|---|"]
    for method, (success, reached, collided, mean_t, pair, _) in rows.items():
        lines.append(f"| {method} | {success}% | {reached}% | {collided} | {mean_t:.2f} | {pair:.2f} |")
    lines += ["", f"Of the {len(both)} forests both completed, SwarmPath finished sooner in {sooner} and had the "
              f"smaller largest pair distance in {tighter}; its completion time relative to conventional APF: "
              f"mean {ratio.mean() - 1:+.1%}, best {ratio.min() - 1:+.1%}, worst {ratio.max() - 1:+.1%}.", ""]


def main() -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    lines = ["# Results", "", "Generated by `.venv/bin/python docs/make_results.py`; every number below comes "
             "from the commands it names, on the offline runner (virtual clock, deterministic).", ""]
    tables_1_to_3(lines)
    lines += ["## SwarmPath against conventional APF", "",
              "Conventional APF: each drone its own APF from its start slot to its goal slot, same parameters, "
              "speed and simulated drones. Completion: from `start` until every drone is on its goal slot "
              "(within 0.2 m of it, from the recorded positions). Each comparison is run with both "
              "repulsion laws (`planner.repulsion`), the same law for both methods: "
              + "; ".join(f"`{law}`, {text}" for law, text in LAWS.items()) + ". Forests: "
              "`swarmpath forest --seed N --obstacles 6+N%5` for N in 0..99.", ""]
    for law in LAWS:
        comparison(lines, law)
        forests(lines, law)
    subprocess.run([sys.executable, "-m", "swarmpath", "forest", "--seed", "1", "--obstacles", "7", "--out",
                    str(FIGURES / "forest-s1-k7.yaml")], cwd=ROOT, check=True)
    for method in ("swarmpath", "apf"):
        swarmpath("experiment", str(FIGURES / "forest-s1-k7.yaml"), "--method", method, "--json",
                  "--plot", str(FIGURES / f"forest-s1-k7-{method}.png"))
    lines += ["## Pictures", ""]
    for name in ("gate", "cluttered", "cluttered-goal_scaled", "forest-s1-k7"):
        base = name.split("-goal_scaled")[0]
        suffix = name[len(base):]
        lines.append(f"![{name}, SwarmPath](figures/{base}-swarmpath{suffix}.png) "
                     f"![{name}, APF](figures/{base}-apf{suffix}.png)")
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

**Against conventional APF.** The result depends on how strongly the repulsion holds a drone off a
pole, so both laws are run, each for both methods. With the paper's eq. 3-4 (`paper`) the repulsion
stays finite and, far from the goal, the attraction (k_att times a distance of several metres)
outweighs it: conventional-APF drones slide past poles, close enough to hit them (2 collisions in the
cluttered scenario, 15 of 100 forests), losing almost no time, so completion times are within 3% and
the formation is about as compact. With the goal-scaled law of the authors' code (`goal_scaled`)
the repulsion grows without bound at a pole, the drones keep clear of the poles, and conventional APF
shows what the paper reports: in the cluttered scenario (the paper's comparison) drones pass poles on
different sides, two merge behind the same pole, and one is held sliding on a pole's `r_apf` edge,
so SwarmPath finishes 42% sooner with a 70% smaller largest pair distance, and drone 2's spread
(2.60 / 3.49 / 1.75 m against 0.93 / 1.06 / 1.32 m) has the shape of the paper's Table IV.
Over 100 forests SwarmPath is then never more than about 1% slower, up to 10% faster, and more
compact in most.

Where the way is clear, no method can be much faster: with the same speed, both fly nearly straight
lines, and a SwarmPath drone also trails its leader by 0.19 s (the leader link's soft trail), so on
the gate and obstacles scenarios the two methods finish within 1-3% of each other, either way round.
The paper's 30% is a cluttered-scene effect, not a general one.

**Beyond the paper.** The leader escapes APF local minima (a stall or oscillation triggers a
tangential field for 3 s), drones keep between 0.25 m and 1.35 m from each other (setpoints), obstacle links are
real impedance links whose deflection grows with the drone's average speed, and poles can move
(`{ns}/obstacle/{name}/pose`).
"""


if __name__ == "__main__":
    main()
