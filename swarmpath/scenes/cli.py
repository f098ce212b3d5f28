"""``swarmpath forest --seed N --obstacles K``: a random pole forest between start and goal;
``swarmpath forest --kind wall|door|pocket|u|corridor|dense --seed N``: a scene of one of the families in
:mod:`swarmpath.scenes.families`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from shared.scenario import MAX_DRONES, parse_scenario
from swarmpath.scenes.families import KINDS, scene_dict
from swarmpath.scenes.forest import ForestError, forest_dict


def add_forest_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, required=True, help="random seed")
    parser.add_argument("--kind", choices=("forest", *KINDS), default="forest",
                        help="a random forest (default), or a scene of walls, doors, pockets, U shapes, corridors")
    parser.add_argument("--obstacles", type=int, metavar="K", help="number of poles (forests only)")
    parser.add_argument("--drones", type=int, default=4, help="swarm size (default %(default)s)")
    parser.add_argument("--out", metavar="FILE.yaml", help="write here (default: stdout)")


def forest(args: argparse.Namespace) -> int:
    try:
        if not 1 <= args.drones <= MAX_DRONES:
            raise ForestError(f"--drones must be 1..{MAX_DRONES}")
        if args.kind == "forest":
            if args.obstacles is None:
                raise ForestError("a forest needs --obstacles K")
            raw = forest_dict(args.seed, args.obstacles, args.drones)
        else:
            raw = scene_dict(args.kind, args.seed, args.drones)
        parse_scenario(raw, raw["name"])
    except ValueError as exc:
        print(f"swarmpath forest: {exc}", file=sys.stderr)
        return 2
    text = f"# {raw['description']}\n" + yaml.safe_dump(raw, sort_keys=False, default_flow_style=None)
    if args.out:
        try:
            Path(args.out).write_text(text)
        except OSError as exc:
            print(f"swarmpath forest: {args.out}: {exc.strerror}", file=sys.stderr)
            return 2
    else:
        sys.stdout.write(text)
    return 0
