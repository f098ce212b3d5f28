"""``swarmpath-mocap``: motion-capture ingest (``--source sim``: the simulator's truth, with effects;
``--source motioncapture --type T --hostname H``: a real system through libmotioncapture)."""

from __future__ import annotations

import dataclasses
import sys

from services.mocap_bridge.motioncapture_source import TYPES
from services.mocap_bridge.node import MocapNode
from services.mocap_bridge.registry import SOURCES
from services.mocap_bridge.source import SourceError, SourceOptions
from shared.keys import check_name, group_instance
from shared.runtime import run_service, service_parser
from shared.scenario import MocapParams


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("SwarmPath motion-capture bridge (effects default to the scenario's mocap options)",
                            prog="swarmpath-mocap")
    parser.add_argument("--source", choices=sorted(SOURCES), default="sim", help="pose source (default %(default)s)")
    parser.add_argument("--type", choices=TYPES, help="motion-capture system (with --source motioncapture)")
    parser.add_argument("--hostname", help="motion-capture server address (with --source motioncapture)")
    parser.add_argument("--mocap-option", action="append", default=[], metavar="KEY=VALUE",
                        help="extra libmotioncapture setting, repeatable (e.g. for --type mock: "
                             "rigid_bodies='cf1(0,0,0,1,0,0,0)' frequency=100)")
    parser.add_argument("--drones", metavar="ID[,ID...]", help="drones to track (default: all)")
    parser.add_argument("--rate", type=float, dest="rate_hz", help="frame rate [Hz] (default 100)")
    parser.add_argument("--noise", type=float, dest="noise_m", help="position noise, 1 sigma [m] (default 0.0005)")
    parser.add_argument("--latency", type=float, dest="latency_s", help="latency [s] (default 0.005)")
    parser.add_argument("--dropout-prob", type=float, dest="dropout_prob",
                        help="probability per drone and frame that a dropout starts (default 0)")
    parser.add_argument("--dropout-burst", type=int, dest="dropout_burst", help="dropout length [frames] (default 1)")
    parser.add_argument("--seed", type=int, help="random seed for noise and dropouts (default 0)")
    parser.add_argument("--per-drone-poses", action="store_true",
                        help="also publish each drone's pose on {ns}/drone/{id}/pose (every service reads the frames "
                             "on {ns}/mocap/{instance}/frame; this is for tools wanting one key per drone)")
    args = parser.parse_args(argv)
    try:
        drones = [check_name("drone id", d.strip()) for d in args.drones.split(",")] if args.drones else None
    except ValueError as exc:
        parser.error(str(exc))
    flags = {k: getattr(args, k) for k in ("rate_hz", "noise_m", "latency_s", "dropout_prob", "dropout_burst", "seed")
             if getattr(args, k) is not None}
    try:  # the scenario's own bounds, before any session: each field is bounded on its own
        dataclasses.replace(MocapParams(), **flags)
    except ValueError as exc:
        parser.error(str(exc))

    options = SourceOptions(args.type, args.hostname, tuple(args.mocap_option))

    def make(ctx):
        effects = dataclasses.replace(ctx.scenario.mocap, **flags)  # raises ValueError on bad values
        ids = drones or list(ctx.scenario.drone_ids)
        unknown = set(ids) - set(ctx.scenario.drone_ids)
        if unknown:
            raise ValueError(f"drones {', '.join(sorted(unknown))} are not in the scenario")
        if args.instance == "main" and drones:
            ctx.instance = group_instance(ids)
        try:
            source = SOURCES[args.source](ctx.scenario, ids, effects, options)
        except SourceError as exc:
            raise ValueError(str(exc)) from None  # one line, exit 2
        return MocapNode(ctx, ids, source, per_drone_poses=args.per_drone_poses)

    return run_service("mocap", args, make)


if __name__ == "__main__":
    sys.exit(main())
