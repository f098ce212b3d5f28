"""How much faster than real time offline experiments run (prints figures; not a test).

    .venv/bin/python benchmarks/bench_experiment.py

1. ``swarmpath experiment scenarios/gate.yaml`` as a whole process, start-up included:
   simulated mission time / wall time (best of 5).
2. A batch stepped together (a 4x4 impedance sweep, and 100 random forests): the sum over runs of
   each run's simulated time (take-off to landed) / wall time.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shared.scenario import load_scenario  # noqa: E402
from swarmpath.forest import forest_scenario  # noqa: E402
from swarmpath.offline import OfflineBatch  # noqa: E402
from swarmpath.sweep import expand_grid  # noqa: E402


def whole_process(scenario: str) -> tuple[float, float]:
    batch = OfflineBatch([load_scenario(ROOT / scenario)])
    batch.run()
    sim_s = float(batch.done_s[0])
    walls = []
    for _ in range(5):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "swarmpath", "experiment", scenario, "--json"], cwd=ROOT,
                       check=False, capture_output=True)
        walls.append(time.perf_counter() - t)
    return sim_s, min(walls)


def batch_speed(scenarios: list) -> tuple[int, float, float]:
    t = time.perf_counter()
    batch = OfflineBatch(scenarios)
    batch.run()
    wall = time.perf_counter() - t
    return len(scenarios), float(batch.done_s.sum()), wall


def main() -> None:
    sim_s, wall = whole_process("scenarios/gate.yaml")
    print(f"experiment gate (whole process): {sim_s:.1f} s simulated in {wall:.2f} s wall = "
          f"{sim_s / wall:.0f}x real time")
    gate = load_scenario(ROOT / "scenarios/gate.yaml")
    grid = expand_grid(gate, ["impedance.damping=12.5,12.6,12.7,12.8", "impedance.stiffness=20.8,21,28,29"])
    for label, runs in (("sweep 4x4 (gate)", [sc for _, sc in grid]),
                        ("100 forests, 6-10 poles", [forest_scenario(seed, 6 + seed % 5) for seed in range(100)])):
        n, sim_total, wall = batch_speed(runs)
        print(f"batch {label}: {n} runs, {sim_total:.0f} s simulated in {wall:.2f} s wall = "
              f"{sim_total / wall:.0f}x real time")


if __name__ == "__main__":
    main()
