"""Zenoh wiring of the mocap bridge: frames from a pose source out as one ``{ns}/mocap/{instance}/frame``
(every drone in the frame: what every service reads), ``{ns}/drone/{id}/pose`` (the same per drone, only
with ``--per-drone-poses``, for tools that want one key per drone) and ``{ns}/obstacle/{name}/pose``. A pose's
stamp is its frame's (capture time, or arrival for real systems).

Bodies are matched by name: a tracked drone's id, or a scenario pole's name (published with the pole's
radius); any other body is ignored. A body not seen for ``VANISHED_AFTER_S`` is reported (logged once, and
in the bridge's ``{ns}/mocap/{instance}/status``) and nothing is published for it: its drone's watchdog on
the radio bridge lands it, never a silently held pose. That status, twice a second, gives every expected
body's state (tracked, vanished, never seen), its frame rate over the last second and its age. A body whose
position or orientation no message may carry (not finite, or beyond the contract's bounds: a system's
glitch) is dropped from its frame and counted as a bad input; the frame's other bodies still go out.

A frame is handled as arrays: where each name's row goes is worked out once per list of names (a system
sends the same names frame after frame), and each body's bookkeeping is a row of an array.
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from services.mocap_bridge.source import Frame, PoseSource, SourceError
from shared import keys as topics
from shared import messages as m
from shared.clock import wall_ns
from shared.freshness import FreshnessRule
from shared.runtime import ServiceContext
from shared.units import NS_PER_S

TRUTH_RULE = FreshnessRule(max_age_s=0.1, max_future_s=0.02)
"""The simulator's truth comes from the radio bridge on this host: a stamp 20 ms ahead is already a lie (it
would hold back the capture grid and starve the drones of poses), one 100 ms old is no longer the truth."""
VANISHED_AFTER_S = 0.1
STATUS_PERIOD_S = 0.5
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
    known_index: np.ndarray         # ... and each one's index in ``MocapNode.known``
    all_drones: bool                # every row a tracked drone, in order: the frame's arrays go out as they are


def _rows_of(array: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``array[rows]``, read-only (a message takes a read-only float64 array as it is, without a copy)."""
    taken = array[rows]
    taken.flags.writeable = False
    return taken


class MocapNode:
    """Publishes each frame's bodies as they become ready; reports bodies that vanish."""

    def __init__(self, ctx: ServiceContext, drone_ids: list[str], source: PoseSource,
                 per_drone_poses: bool = False) -> None:
        assert ctx.scenario is not None
        self.ctx, self.source = ctx, source
        if source.needs_truth:
            ctx.subscribe(topics.SIM_TRUTH)
        self.tracked = frozenset(drone_ids)
        self.pose_out = {d: ctx.outlet(ctx.keys.pose(d)) for d in drone_ids} if per_drone_poses else {}
        self.frame_out = ctx.outlet(ctx.keys.mocap_frame(ctx.instance))
        self.poles = {o.name: o for o in ctx.scenario.obstacles}
        self.pole_out = {name: ctx.outlet(ctx.keys.obstacle_pose(name)) for name in self.poles}
        self.known = [*drone_ids, *self.poles]
        """Every body the bridge publishes: the drones tracked, then the scenario's poles."""
        self._known_index = {name: i for i, name in enumerate(self.known)}
        self.expected = self.known[:len(drone_ids)] if source.needs_truth else self.known  # the simulator: drones only
        self.last_seen_ns = np.full(len(self.known), -1, dtype=np.int64)
        """Per known body, the stamp [ns] of the last frame it was in (-1: never)."""
        self.vanished = np.zeros(len(self.known), dtype=bool)
        self.in_window = np.zeros(len(self.known), dtype=np.int64)
        """Per known body, how many frames of the last ``RATE_WINDOW_S`` it was in."""
        self._window: collections.deque[tuple[int, np.ndarray]] = collections.deque()
        """The frames of the last ``RATE_WINDOW_S``: (stamp [ns], the known bodies in it)."""
        self._layout: tuple[tuple[str, ...], _Layout] | None = None
        self.status_out = ctx.outlet(ctx.keys.mocap_status(ctx.instance))
        self._next_status_ns = 0

    def _layout_of(self, names: tuple[str, ...]) -> _Layout:
        if self._layout is not None and self._layout[0] == names:
            return self._layout[1]
        drone_rows: dict[str, int] = {}
        pole_rows: dict[str, int] = {}
        for row, name in enumerate(names):
            if name in self.tracked:
                drone_rows.setdefault(name, row)
            elif name in self.pole_out:
                pole_rows.setdefault(name, row)
        known = {**drone_rows, **pole_rows}
        layout = _Layout(np.array(list(drone_rows.values()), dtype=np.intp), tuple(drone_rows),
                         tuple((row, name) for name, row in pole_rows.items()),
                         np.array(list(known.values()), dtype=np.intp),
                         np.array([self._known_index[name] for name in known], dtype=np.intp),
                         tuple(drone_rows) == names)
        self._layout = (names, layout)
        return layout

    def _fine_rows(self, frame: Frame, layout: _Layout) -> np.ndarray | None:
        """None if every row may go out (the common case: two comparisons); else, per row, whether it may. A
        known body that may not is counted and logged."""
        positions, orientations = frame.positions, frame.orientations
        if not len(positions) or (np.abs(positions).max() <= POSITION_LIMIT_M  # NaN compares False: slow path
                                  and np.abs(orientations).max() <= ORIENTATION_LIMIT):
            return None
        fine = ((np.abs(positions) <= POSITION_LIMIT_M).all(axis=1)
                & (np.abs(orientations) <= ORIENTATION_LIMIT).all(axis=1))
        bad = layout.known_rows[~fine[layout.known_rows]]
        if bad.size:
            self.ctx.drop_bad("bodies", f"the {self.source.name} source",
                              f"{', '.join(frame.names[row] for row in bad[:5])}: position not finite or beyond "
                              f"{POSITION_LIMIT_M:g} m, or orientation not a unit quaternion", count=int(bad.size))
        return fine

    def _publish(self, frame: Frame) -> None:
        layout = self._layout_of(frame.names)
        fine = self._fine_rows(frame, layout)
        drone_rows, drone_ids, known_rows, known_index = (layout.drone_rows, layout.drone_ids, layout.known_rows,
                                                          layout.known_index)
        if fine is not None:
            kept = fine[drone_rows]
            drone_ids = tuple(d for d, keep in zip(drone_ids, kept.tolist(), strict=True) if keep)
            drone_rows = drone_rows[kept]
            kept = fine[known_rows]
            known_rows, known_index = known_rows[kept], known_index[kept]
        if drone_ids:  # the one message every service reads
            whole = layout.all_drones and fine is None
            positions = frame.positions if whole else _rows_of(frame.positions, drone_rows)
            orientations = frame.orientations if whole else _rows_of(frame.orientations, drone_rows)
            self.frame_out.publish(m.MocapFrame, frame.stamp_ns, ids=drone_ids, positions=positions,
                                   orientations=orientations)
            if self.pose_out:
                for drone_id, position, orientation in zip(drone_ids, positions.tolist(), orientations.tolist(),
                                                           strict=True):
                    self.pose_out[drone_id].publish(m.Pose, frame.stamp_ns, position=tuple(position),
                                                    orientation=tuple(orientation))
        for row, name in layout.pole_rows:
            if fine is None or fine[row]:
                self.pole_out[name].publish(m.ObstaclePose, frame.stamp_ns,
                                            position=tuple(frame.positions[row].tolist()),
                                            radius=self.poles[name].radius)
        self.last_seen_ns[known_index] = frame.stamp_ns
        self.in_window[known_index] += 1
        self._window.append((frame.stamp_ns, known_index))
        if self.vanished.any():
            back = known_index[self.vanished[known_index]]
            self.vanished[back] = False
            for i in back.tolist():
                self.ctx.log.info("body %s is back", self.known[i])

    def _forget_before(self, now_ns: int) -> None:
        """Drop the frames older than ``RATE_WINDOW_S`` from the rate window."""
        horizon = now_ns - int(RATE_WINDOW_S * NS_PER_S)
        while self._window and self._window[0][0] < horizon:
            self.in_window[self._window.popleft()[1]] -= 1

    def _report_vanished(self, now_ns: int) -> None:
        """Log, in one line per step, the bodies that just vanished (a whole swarm's, when the source stops)."""
        gone = (self.last_seen_ns >= 0) & (self.last_seen_ns < now_ns - int(VANISHED_AFTER_S * NS_PER_S)) \
            & ~self.vanished
        if not gone.any():
            return
        self.vanished |= gone
        names = [self.known[i] for i in np.flatnonzero(gone).tolist()]
        listed = ", ".join(names[:10]) + (f" and {len(names) - 10} more" if len(names) > 10 else "")
        self.ctx.log.warning("%s %s vanished: not seen for %.2f s", "body" if len(names) == 1 else "bodies", listed,
                             (now_ns - int(self.last_seen_ns[gone].max())) / NS_PER_S)

    def body_states(self, now_ns: int) -> tuple[tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
        """Per expected body: state (one of ``BODY_STATES``), rate [Hz] over the last window, age [s] (-1: never)."""
        self._forget_before(now_ns)
        count = len(self.expected)
        states, rates, ages = [], [], []
        for seen, vanished, frames in zip(self.last_seen_ns[:count].tolist(), self.vanished[:count].tolist(),
                                          self.in_window[:count].tolist(), strict=True):
            states.append("unseen" if seen < 0 else "vanished" if vanished else "tracked")
            rates.append(round(frames / RATE_WINDOW_S, 1))
            ages.append(-1.0 if seen < 0 else round(max(now_ns - seen, 0) / NS_PER_S, 3))
        return tuple(states), tuple(rates), tuple(ages)

    def _publish_status(self, now_ns: int) -> None:
        if now_ns < self._next_status_ns:
            return
        self._next_status_ns = now_ns + int(STATUS_PERIOD_S * NS_PER_S)
        states, rates, ages = self.body_states(now_ns)
        self.status_out.publish(m.MocapStatus, now_ns, source=self.source.name, bodies=tuple(self.expected),
                                states=states, rates_hz=rates, ages_s=ages)

    def step(self, now_ns: int) -> None:
        """Feed the source what arrived, publish what is ready at ``now_ns`` [ns, wall clock]."""
        latest, _ = self.ctx.mailbox.take()
        for key, payload in latest.items():
            truth = self.ctx.decode_fresh(m.SimTruth, payload, key, TRUTH_RULE, now_ns)
            if truth is not None:  # captured on this host's clock, as a real system stamps its frames
                capture_ns = truth.stamp_ns + self.ctx.skew_ns(key, truth.stamp_ns, now_ns)
                self.source.capture(capture_ns, truth.ids, truth.positions)
        for frame in self.source.frames(now_ns):
            self._publish(frame)
        self._forget_before(now_ns)
        self._report_vanished(now_ns)
        self._publish_status(now_ns)

    def run(self) -> None:
        try:
            while not self.ctx.stop.is_set():
                self.ctx.mailbox.arrived.wait(self.source.wait_s(wall_ns()))
                self.step(wall_ns())
        except SourceError as exc:
            self.ctx.log.error("%s; stopping (the radio bridge lands drones without poses)", exc)
            raise SystemExit(1) from None
        finally:
            self.source.close()
