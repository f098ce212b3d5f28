"""The mocap bridge's logic, pure (no Zenoh, time passed in): which rows of a frame are the scenario's drones
and poles, which may go out, and each expected body's bookkeeping (last seen, vanished, frames over the
rate window).

A frame is handled as arrays: where each name's row goes is worked out once per list of names (a system sends
the same names frame after frame), and each body's bookkeeping is a row of an array.
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from services.mocap_bridge.source import Frame
from shared import messages as m
from shared.units import NS_PER_S

VANISHED_AFTER_S = 0.1
RATE_WINDOW_S = 1.0
"""A body's rate is the number of frames it was in over this window, divided by it [s]."""
_LIMITS = {f.name: f.metadata["limit"] for f in dataclasses.fields(m.MocapFrame) if f.name in ("positions",
                                                                                               "orientations")}
POSITION_LIMIT_M, ORIENTATION_LIMIT = _LIMITS["positions"], _LIMITS["orientations"]
"""The bounds a frame's rows must keep to (the contract's): a body beyond them would make every reader refuse
the whole frame."""


@dataclasses.dataclass(frozen=True)
class _Layout:
    """Where the rows of frames listing one tuple of names go."""

    drone_rows: np.ndarray          # rows of tracked drones (each drone's first, if a name comes twice)
    drone_ids: tuple[str, ...]      # their ids, in that order
    pole_rows: tuple[tuple[int, str], ...]  # (row, pole name) of the scenario's poles
    known_rows: np.ndarray          # rows of every drone and pole ...
    known_index: np.ndarray         # ... and each one's index in ``Tracker.known``
    all_drones: bool                # every row a tracked drone, in order: the frame's arrays go out as they are


@dataclasses.dataclass(frozen=True)
class Sorted:
    """What one frame gives: the drones' rows (read-only arrays), the poles', and what was refused or is back."""

    drone_ids: tuple[str, ...]
    positions: np.ndarray           # (N, 3) [m, world], the drones' rows only
    orientations: np.ndarray        # (N, 4) quaternions (x, y, z, w)
    poles: tuple[tuple[str, np.ndarray], ...]  # (pole name, position [m, world])
    refused: tuple[str, ...]        # known bodies beyond the contract's bounds, dropped from this frame
    back: tuple[str, ...]           # bodies that had vanished and are in this frame


@dataclasses.dataclass(frozen=True)
class Vanished:
    """Bodies that just vanished and the longest any of them has not been seen [s]."""

    names: tuple[str, ...]
    unseen_for_s: float


def _rows_of(array: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``array[rows]``, read-only (a message takes a read-only float64 array as it is, without a copy)."""
    taken = array[rows]
    taken.flags.writeable = False
    return taken


class Tracker:
    """The drones ``drone_ids`` and the poles ``pole_names`` as frames see them; ``expected`` bodies (all, or
    the drones only: the simulator shows no poles) are the ones reported."""

    def __init__(self, drone_ids: list[str], pole_names: list[str], drones_only: bool = False) -> None:
        self.tracked = frozenset(drone_ids)
        self.poles = frozenset(pole_names)
        self.known = [*drone_ids, *pole_names]
        """Every body the bridge publishes: the drones tracked, then the scenario's poles."""
        self._known_index = {name: i for i, name in enumerate(self.known)}
        self.expected = self.known[:len(drone_ids)] if drones_only else self.known
        self.last_seen_ns = np.full(len(self.known), -1, dtype=np.int64)
        """Per known body, the stamp [ns] of the last frame it was in (-1: never)."""
        self.vanished = np.zeros(len(self.known), dtype=bool)
        self.in_window = np.zeros(len(self.known), dtype=np.int64)
        """Per known body, how many frames of the last ``RATE_WINDOW_S`` it was in."""
        self._window: collections.deque[tuple[int, np.ndarray]] = collections.deque()
        """The frames of the last ``RATE_WINDOW_S``: (stamp [ns], the known bodies in it)."""
        self._layout: tuple[tuple[str, ...], _Layout] | None = None

    def _layout_of(self, names: tuple[str, ...]) -> _Layout:
        if self._layout is not None and self._layout[0] == names:
            return self._layout[1]
        drone_rows: dict[str, int] = {}
        pole_rows: dict[str, int] = {}
        for row, name in enumerate(names):
            if name in self.tracked:
                drone_rows.setdefault(name, row)
            elif name in self.poles:
                pole_rows.setdefault(name, row)
        known = {**drone_rows, **pole_rows}
        layout = _Layout(np.array(list(drone_rows.values()), dtype=np.intp), tuple(drone_rows),
                         tuple((row, name) for name, row in pole_rows.items()),
                         np.array(list(known.values()), dtype=np.intp),
                         np.array([self._known_index[name] for name in known], dtype=np.intp),
                         tuple(drone_rows) == names)
        self._layout = (names, layout)
        return layout

    @staticmethod
    def _fine_rows(frame: Frame) -> np.ndarray | None:
        """None if every row may go out (the common case: two comparisons); else, per row, whether it may."""
        positions, orientations = frame.positions, frame.orientations
        if not len(positions) or (np.abs(positions).max() <= POSITION_LIMIT_M  # NaN compares False: slow path
                                  and np.abs(orientations).max() <= ORIENTATION_LIMIT):
            return None
        return ((np.abs(positions) <= POSITION_LIMIT_M).all(axis=1)
                & (np.abs(orientations) <= ORIENTATION_LIMIT).all(axis=1))

    def sort(self, frame: Frame) -> Sorted:
        """The frame's drones and poles that may go out, its bodies marked seen at its stamp."""
        layout = self._layout_of(frame.names)
        fine = self._fine_rows(frame)
        drone_rows, drone_ids, known_rows, known_index = (layout.drone_rows, layout.drone_ids, layout.known_rows,
                                                          layout.known_index)
        refused: tuple[str, ...] = ()
        if fine is not None:
            refused = tuple(frame.names[row] for row in known_rows[~fine[known_rows]].tolist())
            kept = fine[drone_rows]
            drone_ids = tuple(d for d, keep in zip(drone_ids, kept.tolist(), strict=True) if keep)
            drone_rows = drone_rows[kept]
            kept = fine[known_rows]
            known_rows, known_index = known_rows[kept], known_index[kept]
        whole = layout.all_drones and fine is None
        positions = frame.positions if whole else _rows_of(frame.positions, drone_rows)
        orientations = frame.orientations if whole else _rows_of(frame.orientations, drone_rows)
        poles = tuple((name, frame.positions[row]) for row, name in layout.pole_rows if fine is None or fine[row])
        self.last_seen_ns[known_index] = frame.stamp_ns
        self.in_window[known_index] += 1
        self._window.append((frame.stamp_ns, known_index))
        back: tuple[str, ...] = ()
        if self.vanished.any():
            returned = known_index[self.vanished[known_index]]
            self.vanished[returned] = False
            back = tuple(self.known[i] for i in returned.tolist())
        return Sorted(drone_ids, positions, orientations, poles, refused, back)

    def forget_before(self, now_ns: int) -> None:
        """Drop the frames older than ``RATE_WINDOW_S`` from the rate window."""
        horizon = now_ns - int(RATE_WINDOW_S * NS_PER_S)
        while self._window and self._window[0][0] < horizon:
            self.in_window[self._window.popleft()[1]] -= 1

    def newly_vanished(self, now_ns: int) -> Vanished | None:
        """The bodies not seen for ``VANISHED_AFTER_S`` by ``now_ns`` that were not yet reported (each once)."""
        gone = (self.last_seen_ns >= 0) & (self.last_seen_ns < now_ns - int(VANISHED_AFTER_S * NS_PER_S)) \
            & ~self.vanished
        if not gone.any():
            return None
        self.vanished |= gone
        return Vanished(tuple(self.known[i] for i in np.flatnonzero(gone).tolist()),
                        (now_ns - int(self.last_seen_ns[gone].max())) / NS_PER_S)

    def body_states(self, now_ns: int) -> tuple[tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
        """Per expected body: state (one of ``BODY_STATES``), rate [Hz] over the last window, age [s] (-1: never)."""
        self.forget_before(now_ns)
        count = len(self.expected)
        states, rates, ages = [], [], []
        for seen, vanished, frames in zip(self.last_seen_ns[:count].tolist(), self.vanished[:count].tolist(),
                                          self.in_window[:count].tolist(), strict=True):
            states.append("unseen" if seen < 0 else "vanished" if vanished else "tracked")
            rates.append(round(frames / RATE_WINDOW_S, 1))
            ages.append(-1.0 if seen < 0 else round(max(now_ns - seen, 0) / NS_PER_S, 3))
        return tuple(states), tuple(rates), tuple(ages)
