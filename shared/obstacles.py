"""Obstacles as arrays for the vectorised cores: R runs (or agents), each with up to M poles.

Runs with fewer poles are padded with poles far away and of zero radius, which no field reaches,
so the cores need no masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.scenario import Obstacle

FAR_AWAY_M = 1e6


@dataclass
class ObstacleField:
    """centers (R, M, 2) [m, world]; radius, r_apf, r_imp (R, M) [m]; names per run."""

    centers: np.ndarray
    radius: np.ndarray
    r_apf: np.ndarray
    r_imp: np.ndarray
    names: list[list[str]]

    @classmethod
    def from_runs(cls, runs: list[tuple[Obstacle, ...]]) -> ObstacleField:
        r, m = len(runs), max((len(o) for o in runs), default=0)
        centers = np.full((r, m, 2), FAR_AWAY_M)
        radius, r_apf, r_imp = (np.zeros((r, m)) for _ in range(3))
        for i, obstacles in enumerate(runs):
            for j, o in enumerate(obstacles):
                centers[i, j] = o.center
                radius[i, j], r_apf[i, j], r_imp[i, j] = o.radius, o.r_apf, o.r_imp
        return cls(centers, radius, r_apf, r_imp, [[o.name for o in obstacles] for obstacles in runs])

    def repeat(self, times: int) -> ObstacleField:
        """Each run's obstacles repeated ``times`` (run-major), e.g. one copy per drone."""
        rep = lambda a: np.repeat(a, times, axis=0)  # noqa: E731
        return ObstacleField(rep(self.centers), rep(self.radius), rep(self.r_apf), rep(self.r_imp),
                             [names for names in self.names for _ in range(times)])

    def move(self, run: int, name: str, center: tuple[float, float]) -> bool:
        """Move obstacle ``name`` of ``run`` to ``center``; False if the run has no such obstacle."""
        try:
            j = self.names[run].index(name)
        except ValueError:
            return False
        self.centers[run, j] = center
        return True
