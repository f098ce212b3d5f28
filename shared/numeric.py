"""Small vector helpers for the cores' hot loops (cheaper than ``np.linalg.norm`` on tiny arrays)."""

from __future__ import annotations

import numpy as np


def row_norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt(np.einsum("...i,...i->...", vectors, vectors))


def pair_distances(points: np.ndarray, partners: np.ndarray) -> np.ndarray:
    """Distance (..., N, K) from each of ``points`` (..., N, D) to each of ``partners`` (..., K, D), an axis at a
    time: contiguous (N, K) planes instead of (N, K, D) differences (faster: docs/speed.md, "Choices in the code")."""
    squared = None
    for axis in range(points.shape[-1]):
        along = points[..., :, None, axis] - partners[..., None, :, axis]
        squared = along * along if squared is None else squared + along * along
    return np.sqrt(squared)


def norm_along(vectors: np.ndarray, axis: int) -> np.ndarray:
    """Euclidean norm along ``axis``: ``np.linalg.norm(vectors, axis=axis)`` to the bit, without its overhead."""
    return np.sqrt(np.add.reduce(vectors * vectors, axis=axis))


def clip(values: np.ndarray, low: np.ndarray | float, high: np.ndarray | float) -> np.ndarray:
    """``np.clip(values, low, high)`` to the bit for ``low <= high`` (NaN stays NaN), without its overhead."""
    return np.minimum(np.maximum(values, low), high)


def cap_norm(vectors: np.ndarray, limit: float | np.ndarray) -> np.ndarray:
    """Scale each vector (last axis) down to Euclidean norm at most ``limit``."""
    norm = row_norm(vectors)[..., None]
    return vectors * np.minimum(1.0, limit / np.maximum(norm, 1e-12))
