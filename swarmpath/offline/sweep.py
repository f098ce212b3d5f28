"""``swarmpath sweep SCENARIO --set impedance.damping=12.5,12.6 [--set ...]``: a parameter grid, offline.

Every combination of the ``--set`` values is one run; the runs step together, one batch per core. The
table has one column per combination and, per drone, the path length, then the completion time and
the largest pair distance: the shape of the paper's Tables I-III.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
from typing import Any

from shared.scenario import Scenario, ScenarioError, load_scenario
from swarmpath.offline.pool import WorkerFailed, run_runs
from swarmpath.offline.runner import DEFAULT_TIME_LIMIT_S, METHODS
from swarmpath.progress import progress_bar

SECTIONS = ("planner", "impedance", "follower", "formation")


class SweepError(ValueError):
    """A ``--set`` that cannot be applied."""


def parse_set(text: str, scenario: Scenario) -> tuple[str, list[float] | list[str]]:
    """``section.key=v1,v2,...`` -> (``section.key``, values): numbers, or names for a choice field
    such as ``planner.repulsion``."""
    name, sep, values = text.partition("=")
    section, dot, key = name.partition(".")
    if not sep or not dot or not values:
        raise SweepError(f"--set {text!r}: expected SECTION.KEY=V1,V2,... (e.g. impedance.damping=12.5,12.6)")
    if section not in SECTIONS:
        raise SweepError(f"--set {text!r}: unknown section {section!r} (known: {', '.join(SECTIONS)})")
    params = getattr(scenario, section)
    if key not in {f.name for f in dataclasses.fields(params)}:
        known = ", ".join(f.name for f in dataclasses.fields(params))
        raise SweepError(f"--set {text!r}: {section} has no {key!r} (known: {known})")
    allowed = getattr(type(params), "choices", {}).get(key)
    if allowed:
        names = values.split(",")
        if any(v not in allowed for v in names):
            raise SweepError(f"--set {text!r}: values must be among {', '.join(allowed)}")
        return name, names
    try:
        numbers = [float(v) for v in values.split(",")]
    except ValueError:
        raise SweepError(f"--set {text!r}: values must be numbers") from None
    if any(v <= 0 for v in numbers) and not (section == "formation" and key == "rotation_deg"):
        raise SweepError(f"--set {text!r}: values must be positive")
    return name, numbers


def apply(scenario: Scenario, assignment: dict[str, float | str]) -> Scenario:
    """``scenario`` with the ``section.key`` values of ``assignment`` replaced."""
    changes: dict[str, Any] = {}
    for name, value in assignment.items():
        section, key = name.split(".")
        changes[section] = dataclasses.replace(changes.get(section, getattr(scenario, section)), **{key: value})
    return dataclasses.replace(scenario, **changes)


def expand_grid(scenario: Scenario, sets: list[str]) -> list[tuple[dict[str, float | str], Scenario]]:
    """Every combination of the ``--set`` values, with its scenario."""
    axes = [parse_set(text, scenario) for text in sets]
    names = [name for name, _ in axes]
    if len(set(names)) != len(names):
        raise SweepError("each parameter may be --set once")
    combos = itertools.product(*(values for _, values in axes))
    return [(dict(zip(names, combo, strict=True)), apply(scenario, dict(zip(names, combo, strict=True))))
            for combo in combos]


def _value(v: float | str) -> str:
    return v if isinstance(v, str) else f"{v:g}"


def table(results: list[dict[str, Any]], markdown: bool) -> str:
    """The results as a table: one column per grid point, rows per drone and per metric."""
    heads = [", ".join(f"{k.split('.')[-1]}={_value(v)}" for k, v in r["set"].items()) for r in results]
    drones = list(results[0]["drones"]) if results else []
    rows = [[f"{d} path [m]"] + [f"{r['drones'][d]['path_length_m']:.2f}" for r in results] for d in drones]
    rows.append(["completion [s]"] + [f"{r['completion_time_s']:.1f}" if r["completion_time_s"] is not None
                                      else "not reached" for r in results])
    rows.append(["max pair distance [m]"] + [f"{max(p['max_distance_m'] for p in r['pairs'].values()):.2f}"
                                             if r["pairs"] else "-" for r in results])
    rows.append(["collisions"] + [str(r["collisions"]) for r in results])
    header = ["", *heads]
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines)
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    return "\n".join("  ".join(cell.rjust(w) for cell, w in zip(row, widths, strict=True)) for row in [header, *rows])


def add_sweep_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO.yaml")
    parser.add_argument("--set", action="append", required=True, metavar="SECTION.KEY=V1,V2,...",
                        help="parameter values to sweep, repeatable (the grid is every combination)")
    parser.add_argument("--method", choices=METHODS, default="swarmpath")
    output = parser.add_mutually_exclusive_group()
    output.add_argument("--json", action="store_true", help="print JSON")
    output.add_argument("--markdown", action="store_true", help="print a Markdown table")
    parser.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT_S, help="per run [s, simulated]")
    parser.add_argument("--jobs", type=int, metavar="N",
                        help="worker processes (default: one per available core; 1: this process only)")


def run_grid(scenario: Scenario, sets: list[str], method: str = "swarmpath",
             time_limit_s: float = DEFAULT_TIME_LIMIT_S, jobs: int | None = None) -> list[dict[str, Any]]:
    """Run the grid in batches over ``jobs`` worker processes (:func:`~swarmpath.offline.pool.run_runs`); one
    summary (plus its ``set``) per grid point. A progress bar on a terminal."""
    grid = expand_grid(scenario, sets)
    with progress_bar(f"sweep: {len(grid)} runs") as advance:
        results = run_runs([sc for _, sc in grid], method, time_limit_s, jobs=jobs, on_progress=advance)
        advance(1.0)
    return [{"set": assignment, **res.summary} for (assignment, _), res in zip(grid, results, strict=True)]


def sweep(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
        expand_grid(scenario, args.set)
    except (ScenarioError, SweepError) as exc:
        print(f"swarmpath sweep: {exc}", file=sys.stderr)
        return 2
    if args.jobs is not None and args.jobs < 1:
        print(f"swarmpath sweep: --jobs must be at least 1 (got {args.jobs})", file=sys.stderr)
        return 2
    try:
        results = run_grid(scenario, args.set, args.method, args.time_limit, jobs=args.jobs)
    except WorkerFailed as exc:
        print(f"swarmpath sweep: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("swarmpath sweep: interrupted", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps({"scenario": scenario.name, "method": args.method, "sets": args.set, "results": results}))
    else:
        print(table(results, args.markdown))
    return 0
