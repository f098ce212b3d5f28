"""How fast the radio bridge's simulated drones run (prints figures; not a test).

    .venv/bin/python benchmarks/bench_sim.py

Steps SimDrones as the radio bridge does (100 Hz loop, 5 ms substeps), all drones flying and
tracking moving setpoints, on one core, and prints simulated time / wall time per swarm size. Real
time needs 1x; "half a core" needs 2x.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from services.radio_bridge.core import RadioCore
from services.radio_bridge.safety import SafetyLimits
from services.radio_bridge.sim_backend import FLYING, SimBackend, SimDrones
from shared import messages as m
from shared.scenario import Arena

TICK_S = 0.01


def flying_swarm(n: int, model: str = "point") -> SimDrones:
    """``n`` simulated drones scattered over the arena, taken off and hovering."""
    rng = np.random.default_rng(0)
    sim = SimDrones([f"cf{i}" for i in range(n)], np.column_stack([rng.uniform(-3, 3, (n, 2)), np.zeros(n)]), 1.0,
                    model=model)
    sim.command("takeoff")
    while not (sim.mode == FLYING).all():
        sim.step(TICK_S)
    return sim


def bridge_ratio(n: int, seconds: float = 10.0, model: str = "point") -> float:
    """The bridge's whole per-tick work without the network: decode n setpoints, safety, step,
    encode the truth, n statuses at 10 Hz."""
    sim = flying_swarm(n, model)
    ids = sim.ids
    core = RadioCore(SimBackend(sim), SafetyLimits(Arena((-50.0, -50.0, 0.0), (50.0, 50.0, 3.0))))
    everyone = np.arange(n)
    ticks = int(seconds / TICK_S)
    start = time.process_time()
    for k in range(ticks):
        now = k * TICK_S
        decoded = []
        for i in range(n):
            p = sim.position[i] + (0.004, 0.0, 0.0)
            wire = m.encode(m.Setpoint(stamp_ns=k, seq=k, position=tuple(p.tolist()), velocity=(0.4, 0.0, 0.0),
                                       yaw=0.0))
            decoded.append(m.decode(m.Setpoint, wire))
        core.poses(everyone, sim.position.copy(), None, now)
        core.setpoints(everyone, np.array([s.position for s in decoded]), np.array([s.velocity for s in decoded]), now)
        core.step(now, TICK_S)
        m.encode(m.SimTruth(stamp_ns=k, seq=k, ids=tuple(ids), positions=tuple(map(tuple, sim.position.tolist())),
                            velocities=tuple(map(tuple, sim.velocity.tolist()))))
        if k % 10 == 0:
            for _ in range(n):
                m.encode(m.DroneStatus(stamp_ns=k, seq=k, state="flying", battery_v=4.0, link_quality=1.0,
                                        link_latency_s=0.0, reason=""))
    return seconds / (time.process_time() - start)


def ratio(n: int, seconds: float = 20.0, model: str = "point") -> float:
    sim = flying_swarm(n, model)
    ticks = int(seconds / TICK_S)
    start = time.process_time()
    for k in range(ticks):
        target = sim.position + np.array([0.004, 0.0, 0.0])  # 0.4 m/s along x
        sim.set_setpoints(np.arange(n), target, np.tile([0.4, 0.0, 0.0], (n, 1)))
        sim.step(TICK_S)
        if k % 100 == 0:
            _ = sim.position.tolist()  # what the bridge serialises for the truth message
    return seconds / (time.process_time() - start)


def main() -> None:
    for model in ("point", "quadrotor"):
        print(f"model {model}: drones, simulator alone, radio bridge work per tick (decode, safety, step, encode)")
        for n in (4, 16, 50, 200):
            r, b = ratio(n, model=model), bridge_ratio(n, model=model)
            print(f"{n:6d}  {r:6.1f}x ({100 / r:5.1f}% core)    {b:6.1f}x real time ({100 / b:5.1f}% of one core)")


if __name__ == "__main__":
    main()
