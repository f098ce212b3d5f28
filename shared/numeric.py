"""Small vector helpers for the cores' hot loops (cheaper than ``np.linalg.norm`` on tiny arrays)."""

from __future__ import annotations

import numpy as np


def row_norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt(np.einsum("...i,...i->...", vectors, vectors))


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
