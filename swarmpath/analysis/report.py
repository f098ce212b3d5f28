"""``swarmpath report FILE.mcap [--json] [--plot FILE.png] [--compare OTHER.mcap]``.

The summary of a recorded flight (live or offline: they record the same topics), a trajectory
picture, and with ``--compare`` the per-drone absolute percentage error (APE) between two flights.

APE of drone i, the way the paper's Table V compares simulation and reality: both flights aligned
on their ``start`` command, the other flight's positions interpolated onto this one's time stamps
over the time both cover, ``APE_i = 100 * mean_t |p_i(t) - q_i(t)| / L_i`` with ``L_i`` the drone's
path length in the other flight; the total pools every drone and time stamp the same way.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from shared.mcap_reader import RecordingError, recorded_scenario
from shared.scenario import Scenario, ScenarioError, load_scenario
from swarmpath.analysis.summary import Trajectories, format_summary, load_mission, summarize


def scenario_of(path: Path, override: str | None) -> tuple[Scenario, str]:
    """The scenario a recording flew (``--scenario`` wins over the one stored in it), and its namespace."""
    stored, namespace = recorded_scenario(path)
    if override:
        return load_scenario(override), namespace
    if stored is None:
        raise ScenarioError(f"{path}: no scenario stored in the recording; pass --scenario FILE.yaml")
    return stored, namespace


def ape(flight: Trajectories, reference: Trajectories) -> dict[str, Any]:
    """Per-drone and total APE [%] of ``flight`` against ``reference`` (see the module docstring)."""
    end = min(flight.times[-1], reference.times[-1]) if len(flight.times) and len(reference.times) else -1.0
    mask = (flight.times >= 0) & (flight.times <= end)
    if mask.sum() < 2:
        raise RecordingError("the two flights share no mission time to compare")
    t = flight.times[mask]
    per_drone, errors, lengths = {}, [], []
    ref_index = {d: i for i, d in enumerate(reference.ids)}
    for i, drone in enumerate(flight.ids):
        if drone not in ref_index:
            continue
        q = reference.positions[ref_index[drone]]
        q_at_t = np.column_stack([np.interp(t, reference.times, q[:, k]) for k in range(3)])
        error = np.linalg.norm(flight.positions[i][mask] - q_at_t, axis=1)
        length = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
        per_drone[drone] = round(100.0 * float(error.mean()) / max(length, 1e-9), 3)
        errors.append(error)
        lengths.append(length)
    total = 100.0 * float(np.concatenate(errors).mean()) / max(float(np.mean(lengths)), 1e-9)
    return {"ape_percent": per_drone, "total_ape_percent": round(total, 3), "compared_seconds": round(float(t[-1]), 2)}


def add_report_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", metavar="FILE.mcap")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--plot", metavar="FILE.png", help="draw the trajectories top-down")
    parser.add_argument("--compare", metavar="OTHER.mcap", help="APE of this flight against another")
    parser.add_argument("--scenario", metavar="FILE.yaml", help="the scenario, if the recording has none stored")


def report(args: argparse.Namespace) -> int:
    try:
        path = Path(args.recording)
        if not path.is_file():
            raise RecordingError(f"{path}: no such file")
        scenario, namespace = scenario_of(path, args.scenario)
        traj, start_ns, events = load_mission(path, scenario, namespace)
        summary = summarize(traj, scenario, recording=str(path), started=start_ns is not None, safety_events=events)
        if args.compare:
            other = Path(args.compare)
            if not other.is_file():
                raise RecordingError(f"{other}: no such file")
            other_scenario, other_ns = scenario_of(other, args.scenario)
            other_traj, _, _ = load_mission(other, other_scenario, other_ns)
            summary["compare"] = {"recording": str(other), **ape(traj, other_traj)}
    except (RecordingError, ScenarioError) as exc:
        print(f"swarmpath report: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        from swarmpath.analysis.plot import plot_trajectories

        plot_trajectories(args.plot, scenario, traj.positions, None, f"{scenario.name}: {path.name}")
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
        if "compare" in summary:
            c = summary["compare"]
            per = ", ".join(f"{d} {v:.2f}%" for d, v in c["ape_percent"].items())
            print(f"  APE against {c['recording']}: {per}; total {c['total_ape_percent']:.2f}%")
    return 0
