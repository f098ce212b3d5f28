"""The hot-path helpers stand for NumPy's own functions: the same numbers (to the bit where they say so)."""

from __future__ import annotations

import numpy as np

from shared.numeric import cap_norm, clip, norm_along, pair_distances


def test_norm_along_and_clip_are_numpys_to_the_bit_nan_included() -> None:
    rng = np.random.default_rng(7)
    values = rng.normal(size=(50, 3)) * 10.0
    values[3, 1] = np.nan
    for axis in (0, 1):
        assert np.array_equal(norm_along(values, axis), np.linalg.norm(values, axis=axis), equal_nan=True)
    low, high = -np.ones(3), np.array([1.0, 2.0, 3.0])
    assert np.array_equal(clip(values, low, high), np.clip(values, low, high), equal_nan=True)


def test_pair_distances_match_the_distance_of_every_pair() -> None:
    rng = np.random.default_rng(8)
    points, partners = rng.normal(size=(2, 30, 3)), rng.normal(size=(2, 7, 3))
    expected = np.array([[[np.linalg.norm(p - q) for q in partners[r]] for p in points[r]] for r in range(2)])
    assert np.allclose(pair_distances(points, partners), expected, rtol=1e-15, atol=0.0)


def test_cap_norm_shortens_only_what_is_too_long() -> None:
    vectors = np.array([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0]])
    assert np.allclose(cap_norm(vectors, 1.0), [[0.6, 0.8, 0.0], [0.3, 0.4, 0.0]])
