"""The review's per-drone arrays (services/dashboard/review_rows.py): split per drone in receipt order, and
the frames every drone was seen at, for the pair distances."""

from __future__ import annotations

import numpy as np
import pytest

from services.dashboard.review_rows import RowLog, closest_pairs


def test_rows_are_split_per_drone_in_receipt_order_whatever_order_the_file_had() -> None:
    log = RowLog(3, 3)
    log.add(0.2, 20, np.array([1, 0]), np.array([[1.0, 0, 0], [0.0, 0, 0]]))
    log.add(0.1, 10, np.array([0, 1, 2]), np.array([[0.0, 1, 0], [1.0, 1, 0], [2.0, 1, 0]]))  # written late
    log.finish()
    zero = log.per_drone[0]
    assert zero.t.tolist() == [0.1, 0.2] and zero.rows[:, 1].tolist() == [1.0, 0.0]
    assert log.per_drone[2].t.tolist() == [0.1] and zero.last_at(0.15) == 0 and zero.last_at(0.05) == -1


def test_a_frame_counts_only_when_every_drone_was_seen_at_its_stamp_the_last_sample_of_each_winning() -> None:
    log = RowLog(2, 3)
    log.add(0.10, 100, np.array([0]), np.array([[0.0, 0, 0]]))  # stamp 100 in two messages, cf0 then cf1
    log.add(0.12, 100, np.array([1]), np.array([[3.0, 0, 0]]))
    log.add(0.20, 200, np.array([0]), np.array([[0.0, 0, 0]]))  # stamp 200: only cf0
    log.add(0.30, 300, np.array([0, 1]), np.array([[0.0, 0, 0], [5.0, 0, 0]]))
    log.add(0.31, 300, np.array([1]), np.array([[4.0, 0, 0]]))  # cf1 at 300 again: this one counts
    log.finish()
    times, frames = log.complete_frames()
    assert times.tolist() == [0.12, 0.31] and frames.shape == (2, 2, 3)
    values, which = closest_pairs(frames)
    assert values.tolist() == pytest.approx([3.0, 4.0]) and which.tolist() == [0, 0]


def test_a_log_without_frames_refuses_to_make_them_and_an_empty_one_splits_into_empty_drones() -> None:
    log = RowLog(2, 6, np.float32, frames=False)
    log.finish()
    assert [len(d.t) for d in log.per_drone] == [0, 0] and log.per_drone[1].rows.shape == (0, 6)
    with pytest.raises(AssertionError):
        log.complete_frames()
