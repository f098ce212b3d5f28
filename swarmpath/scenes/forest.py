"""Random pole forests between the course's start and goal (``swarmpath forest --seed N --obstacles K``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from shared.scenario import Scenario, parse_scenario
from swarmpath.scenes.course import FORMATION_RADIUS_M, GOAL, POLE, START, course_dict

FIELD_X = (-2.3, 2.3)
FIELD_Y = (-1.6, 1.6)
MIN_SPACING_M = 1.0
SLOT_CLEARANCE_M = POLE["r_apf"] + 0.3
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


def forest_scenario(seed: int, obstacles: int, drones: int = 4) -> Scenario:
    """:func:`forest_dict` as a validated scenario."""
    raw = forest_dict(seed, obstacles, drones)
    return parse_scenario(raw, raw["name"])
