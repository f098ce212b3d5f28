"""Clutter that fights back: seeded families of pole layouts real labs build (``swarmpath forest --kind K``).

Every scene shares the forests' course (start (-3.5, 0), goal (3.5, 0), a 4-drone ring of radius 0.6) and
pole type, in a wider arena. Poles in a line stand ``WALL_SPACING_M`` apart centre to centre, so their
``r_imp`` circles overlap: no drone fits between two of them.

* ``wall``: a straight wall across the course, off-centre, with open ends to go round;
* ``door``: a longer wall with one door in it the formation fits through;
* ``pocket``: an L, a wall across the course and an arm back toward the start on one side;
* ``u``: a U opening toward the start (back wall and two arms), facing the swarm, to be gone round;
* ``corridor``: two walls along the course, a corridor wider than the formation between them;
* ``dense``: 14-18 poles at random, at least ``DENSE_SPACING_M`` apart.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shared.scenario import Scenario, parse_scenario
from swarmpath.scenes.course import FORMATION_RADIUS_M, GOAL, POLE, START, course_dict

KINDS = ("wall", "door", "pocket", "u", "corridor", "dense")
WALL_SPACING_M = 0.3
DOOR_WIDTH_M = (1.9, 2.3)
"""Door openings [m] between the poles' centres either side: the formation (1.2 m across) plus its
drones' r_imp circles fit (slots 0.6 m either side of the centre line, 0.28 + 0.05 + margin clear)."""
CORRIDOR_WIDTH_M = (2.2, 2.6)
DENSE_SPACING_M = 0.7
ARENA = {"min": [-5.0, -4.0, 0.0], "max": [5.0, 4.0, 2.0]}
KEEP_CLEAR_M = FORMATION_RADIUS_M + POLE["r_apf"] + 0.2
"""No pole this near [m] the start or goal centre (the formation takes off and lands clear)."""


def _line(a: np.ndarray, b: np.ndarray, skip: tuple[float, float] | None = None) -> list[np.ndarray]:
    """Poles from ``a`` to ``b`` every ``WALL_SPACING_M`` (both ends included); ``skip`` leaves out those whose
    distance along the line lies within (from, to) [m]: a door."""
    length = float(np.linalg.norm(b - a))
    count = max(2, round(length / WALL_SPACING_M) + 1)
    poles = []
    for k in range(count):
        s = length * k / (count - 1)
        if skip and skip[0] < s < skip[1]:
            continue
        poles.append(a + (b - a) * s / length)
    return poles


def _rotate(points: list[np.ndarray], angle: float, about: np.ndarray) -> list[np.ndarray]:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return [about + rot @ (p - about) for p in points]


def _layout(kind: str, rng: np.random.Generator) -> list[np.ndarray]:
    y0 = rng.uniform(-0.6, 0.6)
    x0 = rng.uniform(-0.8, 0.8)
    tilt = np.radians(rng.uniform(-20.0, 20.0))
    centre = np.array([x0, y0])
    if kind in ("wall", "door"):
        half = rng.uniform(1.2, 1.8) if kind == "wall" else rng.uniform(2.2, 3.0)
        a, b = np.array([x0, y0 - half]), np.array([x0, y0 + half])
        skip = None
        if kind == "door":
            width = rng.uniform(*DOOR_WIDTH_M)
            at = float(np.clip(half - y0 + rng.uniform(-0.3, 0.3), width / 2 + 0.3, 2 * half - width / 2 - 0.3))
            skip = (at - width / 2, at + width / 2)  # about where the course crosses the wall
        return _rotate(_line(a, b, skip), tilt, centre)
    if kind == "pocket":
        half, arm = rng.uniform(1.0, 1.5), rng.uniform(0.9, 1.5)
        side = rng.choice([-1.0, 1.0])
        corner = np.array([x0, y0 + side * half])
        wall = _line(np.array([x0, y0 - side * half]), corner)
        return _rotate(wall + _line(corner, corner - np.array([arm, 0.0]))[1:], tilt, centre)
    if kind == "u":
        half, arm = rng.uniform(0.9, 1.4), rng.uniform(0.8, 1.4)
        top, bottom = np.array([x0, y0 + half]), np.array([x0, y0 - half])
        back = _line(bottom, top)
        arms = _line(top, top - np.array([arm, 0.0]))[1:] + _line(bottom, bottom - np.array([arm, 0.0]))[1:]
        return _rotate(back + arms, tilt, centre)
    if kind == "corridor":
        width = rng.uniform(*CORRIDOR_WIDTH_M)
        x_from, x_to = rng.uniform(-2.0, -1.2), rng.uniform(1.2, 2.0)
        offset = rng.uniform(-0.2, 0.2)
        left = _line(np.array([x_from, offset + width / 2]), np.array([x_to, offset + width / 2]))
        right = _line(np.array([x_from, offset - width / 2]), np.array([x_to, offset - width / 2]))
        return left + right
    if kind == "dense":
        count = int(rng.integers(14, 19))
        poles: list[np.ndarray] = []
        for _ in range(20_000):
            if len(poles) == count:
                break
            p = np.array([rng.uniform(-2.3, 2.3), rng.uniform(-1.8, 1.8)])
            if not poles or np.linalg.norm(np.array(poles) - p, axis=1).min() >= DENSE_SPACING_M:
                poles.append(p)
        return poles
    raise ValueError(f"unknown scene kind {kind!r} (known: {', '.join(KINDS)})")


def scene_dict(kind: str, seed: int, drones: int = 4) -> dict[str, Any]:
    """A scenario mapping of family ``kind``, seeded."""
    rng = np.random.default_rng([KINDS.index(kind) if kind in KINDS else 99, seed])
    poles = [p for p in _layout(kind, rng)
             if min(np.linalg.norm(p - np.array(START)), np.linalg.norm(p - np.array(GOAL))) >= KEEP_CLEAR_M]
    return course_dict(f"{kind}-s{seed}", f"{kind} scene, seed {seed} (swarmpath forest --kind {kind})", drones,
                       poles, ARENA)


def scene(kind: str, seed: int, drones: int = 4) -> Scenario:
    """:func:`scene_dict` as a validated scenario."""
    raw = scene_dict(kind, seed, drones)
    return parse_scenario(raw, raw["name"])
