"""``make sitl``: flights against the real firmware, each from a fresh ``swarmpath sitl`` (the drones back on
their start slots, the supervisors unlocked), printed as the tables of docs/results.md, "Against the real
firmware".

- The pole (scenarios/pole.yaml, two drones) ``--flights`` times in a row: goal, safety events, collisions,
  closest approaches, the firmware's estimate against the truth.
- The paper's two cases (the gate; the gate with obstacles) with as many drones as ``--drones`` (each firmware
  costs about 0.4 core), flown with the firmware's PID and Mellinger controllers and compared with
  ``swarmpath experiment`` of the same scenario (``swarmpath report --compare``: the paper's Table V, APE).

    python -m swarmpath.sitl.campaign [--flights 3] [--drones 2] [--docs docs/results.md]

With ``--docs`` the section "Against the real firmware" of that file is rewritten (from its heading to the next
``## ``; added before "Clutter that fights back" if it has none).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from datetime import date
from pathlib import Path

import yaml

from shared.keys import Keys
from swarmpath.analysis.estimate import estimate_errors
from swarmpath.live.processes import ProcessGroup, free_port
from swarmpath.live.router import READY_LINE as ROUTER_READY
from swarmpath.sitl.cli import READY_LINE as SITL_READY

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
HEADING = "## Against the real firmware"
BEFORE = "## Clutter that fights back"
INTRO = """The same missions flown against the Crazyflie firmware itself (`swarmpath sitl`: CrazySim's Linux build,
its Kalman filter, controllers and supervisor, behind our physics bridge; docs/hardware.md, "Against the real
firmware"), through unmodified cflib, each flight from a fresh firmware. The second table is the paper's Table V
against the firmware instead of real drones: `swarmpath report --compare` of each flight against `swarmpath
experiment` of the same scenario, so it says how far the project's simulator is from the firmware's own control
before any real flight. Two drones of each case: what this 2-core machine holds beside the stack (each firmware
costs about 0.45 of a core)."""
PAPER_APE = {"gate": (6.31, {"cf1": 5.24, "cf2": 6.36, "cf3": 6.01, "cf4": 7.60}),
             "gate_and_obstacles": (7.37, {"cf1": 7.49, "cf2": 3.00, "cf3": 8.55, "cf4": 10.00})}
"""The paper's Table V: total and per-drone APE between its simulated and flown trajectories [%]."""


def _cli(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarmpath", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def fly(scenario: Path, record: Path, controller: str = "pid") -> dict:
    """One flight against fresh firmware: a router, ``swarmpath sitl``, ``swarmpath run --backend cflib``."""
    procs = ProcessGroup(on_line=lambda _name, _line: None)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    try:
        router = procs.start("router", [sys.executable, "-m", "swarmpath", "router", "--listen", endpoint],
                             ready_prefix=ROUTER_READY)
        procs.wait_ready_line(router, 20)
        fleet = record.with_suffix(".fleet.yaml")
        sitl = procs.start("sitl", [sys.executable, "-m", "swarmpath", "sitl", str(scenario), "--crazyflies-out",
                                    str(fleet), "--connect", endpoint, "--controller", controller],
                           ready_prefix=SITL_READY)
        procs.wait_ready_line(sitl, 120)
        run = _cli("run", str(scenario), "--backend", "cflib", "--crazyflies", str(fleet), "--mocap", "sim",
                   "--connect", endpoint, "--record", str(record), "--json", "--timeout", "120")
    finally:
        procs.stop(timeout_s=10.0)
    summary = json.loads(run.stdout) if run.stdout.strip() else {"problem": run.stderr.strip()[-300:]}
    summary["exit"] = run.returncode
    if record.exists():
        summary["estimate"] = {d: (e.worst(e.hover_m), e.worst(e.course_m))
                               for d, e in estimate_errors(record, Keys("swarm")).items()}
    return summary


def with_drones(source: Path, drones: int, folder: Path) -> Path:
    """A copy of the scenario ``source`` flown by its first ``drones`` drones."""
    data = yaml.safe_load(source.read_text())
    data["drones"], data["name"] = drones, f"{data['name']}_{drones}"
    out = folder / f"{source.stem}_{drones}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def _cm(value: float) -> str:
    return f"{100 * value:.1f}"


def pole_table(flights: list[dict]) -> list[str]:
    lines = ["| flight | exit | reached goal | collisions | safety events | closest pair [m] | closest to the pole "
             "[m] | estimate error, hover / course, worst drone [cm] |", "|---|---|---|---|---|---|---|---|"]
    for n, f in enumerate(flights, 1):
        if "problem" in f:
            lines.append(f"| {n} | {f['exit']} | failed: {f['problem']} |")
            continue
        events = sum(len(v) for v in f["safety_events"].values())
        pair = min(p["min_distance_m"] for p in f["pairs"].values())
        pole = min(d["min_obstacle_clearance_m"] for d in f["drones"].values())
        hover = max(h for h, _ in f["estimate"].values())
        course = max(c for _, c in f["estimate"].values())
        lines.append(f"| {n} | {f['exit']} | {'yes' if f['reached_goal'] else 'no'} | {f['collisions']} | {events} | "
                     f"{pair:.2f} | {pole:.2f} | {_cm(hover)} / {_cm(course)} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swarmpath.sitl.campaign", description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=3, help="pole flights in a row (default %(default)s)")
    parser.add_argument("--drones", type=int, default=2, help="drones in the paper's cases (default %(default)s)")
    parser.add_argument("--docs", metavar="FILE.md", help="rewrite the section \"Against the real firmware\" there")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="swarmpath-sitl-campaign-") as tmp:
        folder = Path(tmp)
        flights = [fly(SCENARIOS / "pole.yaml", folder / f"pole-{n}.mcap") for n in range(args.flights)]
        out = [f"`make sitl` ({date.today().isoformat()}): scenarios/pole.yaml, {args.flights} flights, each against "
               "fresh firmware", "", *pole_table(flights), ""]
        out += ["| case | controller | drones | exit | reached goal | collisions | APE per drone [%] | total APE [%] | "
                "paper's total [%] |", "|---|---|---|---|---|---|---|---|---|"]
        for case in ("gate", "gate_and_obstacles"):
            scenario = with_drones(SCENARIOS / f"{case}.yaml", args.drones, folder)
            offline = folder / f"{case}-offline.mcap"
            _cli("experiment", str(scenario), "--record", str(offline), "--json")
            for controller in ("pid", "mellinger"):
                record = folder / f"{case}-{controller}.mcap"
                flown = fly(scenario, record, controller)
                if "problem" in flown:
                    out.append(f"| {case} | {controller} | {args.drones} | {flown['exit']} | failed: "
                               f"{flown['problem']} |")
                    continue
                report = _cli("report", str(record), "--compare", str(offline), "--json")
                compare = json.loads(report.stdout)["compare"] if report.returncode == 0 else None
                per = ", ".join(f"{d} {v:.2f}" for d, v in compare["ape_percent"].items()) if compare else "-"
                total = f"{compare['total_ape_percent']:.2f}" if compare else "-"
                out.append(f"| {case} | {controller} | {args.drones} | {flown['exit']} | "
                           f"{'yes' if flown['reached_goal'] else 'no'} | {flown['collisions']} | {per} | {total} | "
                           f"{PAPER_APE[case][0]:.2f} |")
    print("\n".join(out))
    if args.docs:
        write_section(Path(args.docs), "\n".join([HEADING, "", INTRO, "", *out]) + "\n")
    return 0


def write_section(path: Path, section: str) -> None:
    text = path.read_text()
    if HEADING in text:
        head, rest = text.split(HEADING, 1)
        tail = rest[rest.index("\n## "):] if "\n## " in rest else ""
        path.write_text(head + section + tail)
    elif BEFORE in text:
        head, rest = text.split(BEFORE, 1)
        path.write_text(head + section + "\n" + BEFORE + rest)
    else:
        path.write_text(text.rstrip() + "\n\n" + section)


if __name__ == "__main__":
    sys.exit(main())
