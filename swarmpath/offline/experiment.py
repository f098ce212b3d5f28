"""``swarmpath experiment SCENARIO``: one deterministic offline run (no Zenoh, virtual clock)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from services.radio_bridge.sim_backend import MODELS
from shared.scenario import REPULSION_LAWS, load_scenario_or_report
from swarmpath.analysis.summary import format_summary
from swarmpath.offline.runner import DEFAULT_TIME_LIMIT_S, METHODS, OfflineBatch

EXIT_OK, EXIT_MISSION_FAILED, EXIT_USAGE = 0, 1, 2


def add_experiment_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO.yaml")
    parser.add_argument("--method", choices=METHODS, default="swarmpath",
                        help="swarmpath (leader + impedance links) or apf (each drone its own APF)")
    parser.add_argument("--record", metavar="FILE.mcap", help="record the run (same topics as swarmpath run)")
    parser.add_argument("--json", action="store_true", help="print only the summary as JSON on stdout")
    parser.add_argument("--plot", metavar="FILE.png", help="draw the trajectories top-down")
    parser.add_argument("--model", choices=MODELS, default="point",
                        help="simulated drone model, as the radio bridge's --model (default %(default)s)")
    parser.add_argument("--repulsion", choices=REPULSION_LAWS,
                        help="APF repulsion law for the leader or the APF drones (default: the scenario's, else paper)")
    parser.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT_S,
                        help="mission time limit [s, simulated] (default %(default)s)")


def experiment(args: argparse.Namespace) -> int:
    scenario = load_scenario_or_report(args.scenario, "swarmpath experiment")
    if scenario is None:
        return EXIT_USAGE
    if args.time_limit <= 0:
        print("swarmpath experiment: --time-limit must be positive", file=sys.stderr)
        return EXIT_USAGE
    for flag, value in (("--record", args.record), ("--plot", args.plot)):
        if value and not Path(value).parent.is_dir():
            print(f"swarmpath experiment: {flag} {value}: no such directory", file=sys.stderr)
            return EXIT_USAGE
    if args.repulsion:
        scenario = scenario.with_repulsion(args.repulsion)
    batch = OfflineBatch([scenario], args.method, args.time_limit, args.model)
    recorder = None
    if args.record:
        from swarmpath.offline.record import FrameRecorder  # here: MCAP's writer costs start-up time otherwise

        recorder = FrameRecorder(Path(args.record), batch)
    try:
        result = batch.run(on_tick=recorder.record if recorder else None)[0]
    finally:
        if recorder:
            recorder.close()
    summary = result.summary
    summary["recording"] = args.record
    if args.plot:
        from swarmpath.analysis.plot import plot_trajectories

        plot_trajectories(args.plot, scenario, result.trajectories.positions,
                          result.leader_path if args.method == "swarmpath" else None,
                          f"{scenario.name}: {args.method}")
    print(json.dumps(summary) if args.json else format_summary(summary))
    return EXIT_OK if summary["reached_goal"] and summary["collisions"] == 0 else EXIT_MISSION_FAILED
