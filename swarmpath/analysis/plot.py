"""Top-down trajectory pictures like the paper's figures (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.scenario import Scenario

LEGEND_MAX_DRONES = 10
"""Drones named one by one in the legend up to this many; a larger swarm gets one entry (53 entries for 50
drones took the whole figure and squeezed the plot to a stamp)."""


def plot_trajectories(path: str | Path, scenario: Scenario, positions: np.ndarray, leader: np.ndarray | None,
                      title: str) -> None:
    """Draw drone paths ``positions`` (N, T, 3) [m, world], the leader's path (T, 3), the poles with
    their ``r_apf`` (blue, dashed) and ``r_imp`` (green) circles, start and goal, to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    for o in scenario.obstacles:
        ax.add_patch(plt.Circle(o.center, o.radius, color="0.2"))
        ax.add_patch(plt.Circle(o.center, o.r_apf, fill=False, ls="--", color="tab:blue", lw=0.8))
        ax.add_patch(plt.Circle(o.center, o.r_imp, fill=False, color="tab:green", lw=0.8))
    if leader is not None and len(leader):
        ax.plot(leader[:, 0], leader[:, 1], "k--", lw=1, label="virtual leader")
    named = len(scenario.drone_ids) <= LEGEND_MAX_DRONES
    for i, drone in enumerate(scenario.drone_ids):
        label = drone if named else (f"drones ({len(scenario.drone_ids)})" if i == 0 else None)
        ax.plot(positions[i, :, 0], positions[i, :, 1], lw=1.4 if named else 0.8, label=label)
    starts, goals = scenario.start_slots(), scenario.goal_slots()
    ax.plot(starts[:, 0], starts[:, 1], "o", color="tab:gray", ms=5)
    ax.plot(goals[:, 0], goals[:, 1], "x", color="tab:red", ms=6)
    ax.plot(*scenario.start, "ks", ms=6, label="start")
    ax.plot(*scenario.goal, "r*", ms=10, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
