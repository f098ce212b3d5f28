"""Trajectory pictures stay readable whatever the swarm's size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from shared.scenario import scenario_from_text
from swarmpath.analysis.plot import plot_trajectories
from swarmpath.bench.live import bench_scenario


def _inked_extent(path: Path) -> tuple[float, float]:
    """The fraction of the picture's height and width that its drawing (non-white pixels) spans."""
    import matplotlib.image

    pixels = matplotlib.image.imread(path)[..., :3]
    rows, cols = np.nonzero(pixels.min(axis=2) < 0.9)
    return (rows.max() - rows.min()) / pixels.shape[0], (cols.max() - cols.min()) / pixels.shape[1]


def test_a_fifty_drone_plot_is_not_squeezed_by_its_legend(tmp_path: Path) -> None:
    """53 legend entries (one per drone) took the whole figure: the plot shrank to a quarter of its width."""
    scenario = scenario_from_text(yaml.safe_dump(bench_scenario(50, 2.0)), "bench-50")
    starts, goals = scenario.start_slots(), scenario.goal_slots()
    paths = np.linspace(starts, goals, 20, axis=1)  # (N, T, 3): straight from start to goal
    leader = np.linspace([*scenario.start, 1.0], [*scenario.goal, 1.0], 20)
    picture = tmp_path / "fifty.png"
    plot_trajectories(picture, scenario, paths, leader, "bench-50")
    height, width = _inked_extent(picture)
    assert height > 0.5 and width > 0.8, (height, width)
