"""Clutter that fights back: generated walls, doors, pockets, U shapes, corridors and dense forests, flown
offline with the global guide (services/planner/guide.py). The full campaign (100 scenes of each kind,
both drone models) is ``make scenes``; here a short one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from services.planner.core import scenario_guide
from services.planner.guide import clusters
from swarmpath.offline.pool import run_runs
from swarmpath.scenes.families import KINDS, WALL_SPACING_M, scene, scene_dict
from tests.conftest import ROOT, run_cli

SHORT = 8 if os.environ.get("SWARMPATH_CAMPAIGN") != "full" else 100
CLEARANCE_M, MIN_PAIR_M, MAX_PAIR_M = 0.06, 0.12, 1.5


def test_scenes_are_seeded_valid_and_walls_leave_no_gap_a_drone_passes() -> None:
    for kind in KINDS:
        assert scene_dict(kind, 3) == scene_dict(kind, 3) and scene_dict(kind, 3) != scene_dict(kind, 4)
    wall = scene("wall", 0)
    centers = np.array([o.center for o in wall.obstacles])
    gaps = np.sort(np.linalg.norm(np.diff(centers, axis=0), axis=1))
    assert np.allclose(gaps, WALL_SPACING_M, atol=0.02)  # overlapping r_imp circles: a wall
    assert [len(c) for c in clusters(centers, np.array([o.r_imp for o in wall.obstacles]))] == [len(centers)]
    text = run_cli("forest", "--kind", "u", "--seed", "2")
    assert text.returncode == 0 and "u-s2" in text.stdout
    bad = run_cli("forest", "--kind", "maze", "--seed", "1")
    assert bad.returncode == 2 and "invalid choice" in bad.stderr


def test_the_guide_goes_round_a_wall_and_through_a_door() -> None:
    for kind, seed, through in (("wall", 1, False), ("door", 1, True), ("door", 3, True)):
        sc = scene(kind, seed)
        guide = scenario_guide(sc)
        start, goal = np.array(sc.start), np.array(sc.goal)
        path = guide.plan(start, goal) if guide.blocked(start, goal) else np.array([start, goal])
        assert path is not None and (kind == "door" or guide.blocked(start, goal))
        wall_x = float(np.mean(guide.wall_centers[:, 0]))
        crossing = float(np.interp(wall_x, path[:, 0], path[:, 1]))  # where the way crosses the wall's line
        span = guide.wall_centers[:, 1].min(), guide.wall_centers[:, 1].max()
        assert (span[0] < crossing < span[1]) == through, (kind, seed, crossing, span)


def test_the_paper_s_scenarios_and_the_forests_have_no_walls() -> None:
    from shared.scenario import load_scenario
    from swarmpath.scenes.forest import forest_scenario
    from tests.conftest import SCENARIOS

    for sc in [load_scenario(SCENARIOS / f"{n}.yaml") for n in ("gate", "obstacles", "gate_and_obstacles",
                                                                  "cluttered")] + [forest_scenario(s, 10)
                                                                                   for s in range(20)]:
        assert not scenario_guide(sc).has_walls, sc.name  # the paper's method, untouched


@pytest.mark.parametrize("model", ["point", "quadrotor"])
@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_is_flown_round_or_through_without_touching_a_pole(kind: str, model: str) -> None:
    results = run_runs([scene(kind, seed) for seed in range(SHORT)], time_limit_s=90, model=model)
    reached = 0
    for r in results:
        s = r.summary
        clearance = min(d["min_obstacle_clearance_m"] for d in s["drones"].values())
        pairs = [p for p in s["pairs"].values()]
        assert clearance >= CLEARANCE_M, (s["scenario"], clearance)
        assert min(p["min_distance_m"] for p in pairs) >= MIN_PAIR_M, s["scenario"]
        assert max(p["max_distance_m"] for p in pairs) <= MAX_PAIR_M, s["scenario"]
        reached += s["reached_goal"]
    assert reached >= 0.95 * len(results), f"{kind}: {reached}/{len(results)} reached the goal"


LIVE_KINDS = ["u", "door"] if os.environ.get("SWARMPATH_CAMPAIGN") == "full" else ["u"]
"""Scenes flown live by ``swarmpath run`` (30 s each): the U (the hardest trap) in the suite, the door too in
the full campaign; every kind is flown offline above, through the same adapters."""


@pytest.mark.parametrize("kind", LIVE_KINDS)
def test_swarmpath_run_flies_a_door_and_a_u_scene(kind: str, tmp_path: Path) -> None:
    scenario = tmp_path / f"{kind}.yaml"
    assert run_cli("forest", "--kind", kind, "--seed", "1", "--out", str(scenario)).returncode == 0
    result = subprocess.run([sys.executable, "-m", "swarmpath", "run", str(scenario), "--json", "--record",
                             str(tmp_path / f"{kind}.mcap")], cwd=ROOT, capture_output=True, text=True, timeout=150)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary["reached_goal"] and summary["collisions"] == 0
    assert min(d["min_obstacle_clearance_m"] for d in summary["drones"].values()) >= CLEARANCE_M
