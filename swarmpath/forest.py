"""``swarmpath forest --seed N --obstacles K``: a random pole forest between start and goal;
``swarmpath forest --kind wall|door|pocket|u|corridor|dense --seed N``: a scene of one of the families in
:mod:`swarmpath.scenes`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from shared.scenario import MAX_DRONES, Scenario, parse_scenario

START = (-3.5, 0.0)
GOAL = (3.5, 0.0)
FIELD_X = (-2.3, 2.3)
FIELD_Y = (-1.6, 1.6)
POLE = {"radius": 0.05, "r_apf": 0.45, "r_imp": 0.28}
MIN_SPACING_M = 1.0
SLOT_CLEARANCE_M = POLE["r_apf"] + 0.3
FORMATION_RADIUS_M = 0.6
MAX_TRIES = 20_000


class ForestError(ValueError):
    """The asked-for forest does not fit."""


def forest_dict(seed: int, obstacles: int, drones: int = 4) -> dict[str, Any]:
    """A scenario mapping: ``obstacles`` poles placed uniformly at random (seeded) in the field between
    start and goal, at least ``MIN_SPACING_M`` apart and clear of every start and goal slot."""
    if obstacles < 0:
        raise ForestError("--obstacles must be at least 0")
    rng = np.random.default_rng(seed)
    angles = 2 * np.pi * np.arange(drones) / drones
    ring = np.stack([-FORMATION_RADIUS_M * np.cos(angles), FORMATION_RADIUS_M * np.sin(angles)], axis=1)
    keep_clear = np.concatenate([ring + START, ring + GOAL, [START, GOAL]])
    poles: list[np.ndarray] = []
    tries = 0
    while len(poles) < obstacles:
        tries += 1
        if tries > MAX_TRIES:
            raise ForestError(f"cannot place {obstacles} poles at least {MIN_SPACING_M} m apart; ask for fewer")
        p = np.array([rng.uniform(*FIELD_X), rng.uniform(*FIELD_Y)])
        if np.linalg.norm(keep_clear - p, axis=1).min() < SLOT_CLEARANCE_M:
            continue
        if poles and np.linalg.norm(np.array(poles) - p, axis=1).min() < MIN_SPACING_M:
            continue
        poles.append(p)
    return course_dict(f"forest-s{seed}-k{obstacles}", f"random forest, seed {seed}, {obstacles} poles "
                       "(swarmpath forest)", drones, poles, {"min": [-5.0, -3.0, 0.0], "max": [5.0, 3.0, 2.0]})


def course_dict(name: str, description: str, drones: int, poles: list[np.ndarray],
                arena: dict[str, list[float]]) -> dict[str, Any]:
    """A scenario mapping on the generated scenes' course (``START`` to ``GOAL``, a ring formation), with
    ``poles`` (centres [m, world]) of the ``POLE`` kind in ``arena``."""
    return {
        "name": name,
        "description": description,
        "drones": drones,
        "altitude": 1.0,
        "start": list(START),
        "goal": list(GOAL),
        "formation": {"radius": FORMATION_RADIUS_M, "rotation_deg": 0},
        "obstacles": [{"name": f"pole{i + 1}", "center": [round(float(x), 3), round(float(y), 3)], **POLE}
                      for i, (x, y) in enumerate(poles)],
        "arena": arena,
    }


def forest_scenario(seed: int, obstacles: int, drones: int = 4) -> Scenario:
    """:func:`forest_dict` as a validated scenario."""
    raw = forest_dict(seed, obstacles, drones)
    return parse_scenario(raw, raw["name"])


def add_forest_args(parser: argparse.ArgumentParser) -> None:
    from swarmpath.scenes import KINDS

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
            from swarmpath.scenes import scene_dict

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
