"""How far each drone's own estimate (``drone/*/estimate``, its firmware's ``stateEstimate``) was from the
simulator's truth (``sim/truth``) in a recording: per drone, the error in hover and on the course [m].

An estimate is compared with the truth interpolated at the estimate's stamp (both on the wall clock of the
machine that flew: ``swarmpath sitl`` and the radio bridge share it). It counts while the drone's status says
flying: as hover before the mission's ``start`` command, as the course after it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import decoded_records


@dataclass
class EstimateErrors:
    """One drone's estimate errors [m]: in hover and on the course."""

    hover_m: list[float] = field(default_factory=list)
    course_m: list[float] = field(default_factory=list)

    @staticmethod
    def worst(values: list[float]) -> float:
        return max(values) if values else float("nan")


def estimate_errors(path: str | Path, keys: Keys) -> dict[str, EstimateErrors]:
    """Per drone with estimates and truth in the recording ``path``."""
    estimates: dict[str, list[tuple[int, np.ndarray]]] = {}
    truth_t: list[int] = []
    truth: list[tuple[tuple[str, ...], np.ndarray]] = []
    flying: dict[str, list[tuple[int, bool]]] = {}
    start_ns = None
    for record, msg in decoded_records(path, keys):
        if isinstance(msg, m.Command) and msg.command == m.MissionCommand.START and start_ns is None:
            start_ns = msg.stamp_ns
        if isinstance(msg, m.Estimate):
            estimates.setdefault(keys.name_in(record.topic), []).append((msg.stamp_ns, np.asarray(msg.position)))
        elif isinstance(msg, m.SimTruth):
            truth_t.append(msg.stamp_ns)
            truth.append((msg.ids, np.asarray(msg.positions)))
        elif isinstance(msg, m.DroneStatus):
            flying.setdefault(keys.name_in(record.topic), []).append((msg.stamp_ns, msg.state == m.DroneState.FLYING))
    out: dict[str, EstimateErrors] = {}
    if not truth:
        return out
    times = np.asarray(truth_t)
    for drone_id, rows in estimates.items():
        states = sorted(flying.get(drone_id, []))
        state_stamps = np.array([t for t, _ in states])
        errors = out.setdefault(drone_id, EstimateErrors())
        for stamp, position in rows:
            k = int(np.searchsorted(state_stamps, stamp, side="right")) - 1
            if k < 0 or not states[k][1]:
                continue
            i = int(np.clip(np.searchsorted(times, stamp), 1, len(times) - 1))
            before, after = truth[i - 1], truth[i]
            if drone_id not in before[0] or drone_id not in after[0]:
                continue
            a, b = before[0].index(drone_id), after[0].index(drone_id)
            share = float(np.clip((stamp - times[i - 1]) / max(times[i] - times[i - 1], 1), 0.0, 1.0))
            true_position = before[1][a] + share * (after[1][b] - before[1][a])
            error = float(np.linalg.norm(position - true_position))
            (errors.hover_m if start_ns is None or stamp < start_ns else errors.course_m).append(error)
    return out
