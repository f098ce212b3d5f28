"""How much faster than real time offline experiments run (prints figures; not a test).

    .venv/bin/python benchmarks/bench_experiment.py

1. ``swarmpath experiment scenarios/gate.yaml`` as a whole process, start-up included:
   simulated time (take-off to landed) / wall time (best of 5), and the stepping alone (best of 5).
2. Batches (a 4x4 impedance sweep; 100 and 400 random forests, in one process and over every core with
   ``swarmpath.offline.pool.run_runs``): the sum over runs of each run's simulated time (take-off to landed)
   / wall time (best of 3).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shared.scenario import load_scenario  # noqa: E402
from swarmpath.offline.pool import available_cores, run_runs  # noqa: E402
from swarmpath.offline.runner import OfflineBatch  # noqa: E402
from swarmpath.offline.sweep import expand_grid  # noqa: E402
from swarmpath.scenes.forest import forest_scenario  # noqa: E402


def whole_process(scenario: str) -> tuple[float, float, float]:
    """Simulated time [s], best whole-process wall time [s], best stepping-only wall time [s]."""
    steps = []
    for _ in range(5):
        batch = OfflineBatch([load_scenario(ROOT / scenario)])
        t = time.perf_counter()
        batch.run()
        steps.append(time.perf_counter() - t)
    sim_s = float(batch.done_s[0])
    walls = []
    for _ in range(5):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "swarmpath", "experiment", scenario, "--json"], cwd=ROOT,
                       check=False, capture_output=True)
        walls.append(time.perf_counter() - t)
    return sim_s, min(walls), min(steps)


def batch_speed(scenarios: list, jobs: int) -> tuple[float, float]:
    """Simulated time summed over runs [s], best wall time [s] of 3."""
    walls = []
    for _ in range(3):
        t = time.perf_counter()
        results = run_runs(scenarios, jobs=jobs)
        walls.append(time.perf_counter() - t)
    return sum(r.simulated_s for r in results), min(walls)


def main() -> None:
    sim_s, wall, stepping = whole_process("scenarios/gate.yaml")
    print(f"experiment gate (whole process): {sim_s:.1f} s simulated in {wall:.2f} s wall = "
          f"{sim_s / wall:.0f}x real time; stepping alone {stepping:.2f} s = {sim_s / stepping:.0f}x "
          f"({stepping / (sim_s / 0.01) * 1e6:.0f} us a tick)")
    gate = load_scenario(ROOT / "scenarios/gate.yaml")
    grid = expand_grid(gate, ["impedance.damping=12.5,12.6,12.7,12.8", "impedance.stiffness=20.8,21,28,29"])
    cores = available_cores()
    cases = [("sweep 4x4 (gate)", [sc for _, sc in grid], 1)]
    for count in (100, 400):
        forests = [forest_scenario(seed, 6 + seed % 5) for seed in range(count)]
        cases += [(f"{count} forests, 6-10 poles, one process", forests, 1),
                  (f"{count} forests, 6-10 poles, {cores} workers", forests, cores)]
    for label, runs, jobs in cases:
        sim_total, wall = batch_speed(runs, jobs)
        print(f"batch {label}: {len(runs)} runs, {sim_total:.0f} s simulated in {wall:.2f} s wall = "
              f"{sim_total / wall:.0f}x real time", flush=True)


if __name__ == "__main__":
    main()
