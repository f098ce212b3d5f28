"""A global guide for the APF leader: walls are gone round, doors gone through. Pure, deterministic.

The paper's APF is local: between two poles of a wall their repulsions cancel sideways and the attraction
pulls the leader through the gap. Here poles whose ``r_imp`` circles (plus ``DRONE_MARGIN_M``) touch
form a *cluster*: no drone passes between them, so the cluster is a wall. Single poles stay the APF's
business, exactly as in the paper. When the straight way to the goal crosses a cluster, the leader is
attracted instead toward a point ``LOOKAHEAD_M`` along a shortest path (A* on a grid of ``CELL_M``) that
keeps the whole formation clear of every cluster: each cluster pole inflated by the formation radius,
its ``r_imp`` and the margin. Where no such path exists the guide says so and the leader keeps its APF.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

CELL_M = 0.1
DRONE_MARGIN_M = 0.08
"""Room [m] between two poles' r_imp circles below which no drone passes: the gap counts as closed."""
FORMATION_MARGIN_M = 0.05
LOOKAHEAD_M = 0.8
MAX_CELLS = 200_000
"""The largest grid planned on (a 40 m x 50 m arena at 0.1 m)."""


def clusters(centers: np.ndarray, r_imp: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the poles that form walls: connected groups of two or more whose r_imp circles,
    grown by ``DRONE_MARGIN_M / 2`` each, overlap."""
    n = len(centers)
    if n < 2:
        return []
    reach = r_imp[:, None] + r_imp[None, :] + DRONE_MARGIN_M
    touching = np.linalg.norm(centers[:, None] - centers[None], axis=2) < reach
    label = -np.ones(n, dtype=int)
    groups = []
    for start in range(n):
        if label[start] >= 0:
            continue
        stack, members = [start], []
        label[start] = len(groups)
        while stack:
            i = stack.pop()
            members.append(i)
            for j in np.flatnonzero(touching[i] & (label < 0)):
                label[j] = len(groups)
                stack.append(int(j))
        groups.append(np.array(sorted(members)))
    return [g for g in groups if len(g) >= 2]


def segment_hits(a: np.ndarray, b: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> bool:
    """Whether segment ``a``-``b`` [m] passes within ``radii`` of any of ``centers``."""
    if not len(centers):
        return False
    ab = b - a
    length2 = float(ab @ ab)
    t = np.clip(((centers - a) @ ab) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(centers))
    closest = a + t[:, None] * ab
    return bool((np.linalg.norm(centers - closest, axis=1) < radii).any())


class Guide:
    """The walls of one run and, once planned, a path round them (points (K, 2) [m, world])."""

    def __init__(self, centers: np.ndarray, radius: np.ndarray, r_imp: np.ndarray, formation_radius: float,
                 bounds: tuple[float, float, float, float]) -> None:
        """``bounds``: (x_min, y_min, x_max, y_max) [m] the leader may use."""
        self.bounds = bounds
        self.formation_radius = formation_radius
        self.path: np.ndarray | None = None
        self.set_poles(centers, radius, r_imp)

    def set_poles(self, centers: np.ndarray, radius: np.ndarray, r_imp: np.ndarray) -> None:
        """(Re)build the walls from the poles' centres (M, 2), radii and r_imp (M,) [m]; forgets the path."""
        walls = clusters(np.asarray(centers, float), np.asarray(r_imp, float))
        members = np.concatenate(walls) if walls else np.zeros(0, dtype=int)
        self.wall_centers = np.asarray(centers, float)[members]
        self.clearance = (np.maximum(np.asarray(r_imp, float)[members], np.asarray(radius, float)[members])
                          + self.formation_radius + FORMATION_MARGIN_M)           # what the formation keeps off
        self.path = None
        self.planned = False

    @property
    def has_walls(self) -> bool:
        return len(self.wall_centers) > 0

    def blocked(self, position: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the formation, going straight from ``position`` to ``goal``, would touch a wall."""
        return segment_hits(position, goal, self.wall_centers, self.clearance)

    def plan(self, position: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """A shortest grid path from ``position`` to ``goal`` keeping the formation clear of every wall, or
        None if there is none (the goal walled in, or the start inside a wall's clearance with no way out)."""
        self.planned = True
        x0, y0, x1, y1 = self.bounds
        nx, ny = math.ceil((x1 - x0) / CELL_M) + 1, math.ceil((y1 - y0) / CELL_M) + 1
        if nx * ny > MAX_CELLS:
            self.path = None
            return None
        xs, ys = x0 + CELL_M * np.arange(nx), y0 + CELL_M * np.arange(ny)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        free = np.ones((nx, ny), dtype=bool)
        for c, r in zip(self.wall_centers, self.clearance, strict=True):
            free &= (gx - c[0]) ** 2 + (gy - c[1]) ** 2 > r * r

        def cell(p: np.ndarray) -> tuple[int, int]:
            i, j = round((p[0] - x0) / CELL_M), round((p[1] - y0) / CELL_M)
            return min(max(i, 0), nx - 1), min(max(j, 0), ny - 1)

        start, end = cell(position), cell(goal)
        free[start] = free[end] = True  # the formation stands there already, or must end there
        path_cells = _astar(free, start, end)
        if path_cells is None:
            self.path = None
            return None
        points = np.array([[xs[i], ys[j]] for i, j in path_cells])
        points[0], points[-1] = position, goal
        self.path = points
        return points

    def carrot(self, position: np.ndarray) -> np.ndarray | None:
        """The point ``LOOKAHEAD_M`` along the path beyond the path point nearest ``position`` (None: no path)."""
        if self.path is None:
            return None
        nearest = int(np.argmin(np.linalg.norm(self.path - position, axis=1)))
        steps = np.linalg.norm(np.diff(self.path[nearest:], axis=0), axis=1)
        along = np.cumsum(steps)
        ahead = int(np.searchsorted(along, LOOKAHEAD_M))
        return self.path[min(nearest + ahead + 1, len(self.path) - 1)]


_MOVES = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (-1, -1, math.sqrt(2))]


def _astar(free: np.ndarray, start: tuple[int, int], end: tuple[int, int]) -> list[tuple[int, int]] | None:
    """8-connected A* over ``free`` cells; the cells from ``start`` to ``end``, or None."""
    nx, ny = free.shape
    open_heap = [(0.0, 0.0, start)]
    came: dict[tuple[int, int], tuple[int, int]] = {}
    best = {start: 0.0}
    while open_heap:
        _, cost, here = heapq.heappop(open_heap)
        if here == end:
            path = [here]
            while here in came:
                here = came[here]
                path.append(here)
            return path[::-1]
        if cost > best.get(here, math.inf):
            continue
        for dx, dy, step in _MOVES:
            nxt = (here[0] + dx, here[1] + dy)
            if not (0 <= nxt[0] < nx and 0 <= nxt[1] < ny) or not free[nxt]:
                continue
            new = cost + step
            if new < best.get(nxt, math.inf):
                best[nxt] = new
                came[nxt] = here
                heapq.heappush(open_heap, (new + math.hypot(end[0] - nxt[0], end[1] - nxt[1]), new, nxt))
    return None
