"""Small vector helpers for the cores' hot loops (cheaper than ``np.linalg.norm`` on tiny arrays)."""

from __future__ import annotations

import numpy as np


def row_norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt(np.einsum("...i,...i->...", vectors, vectors))


def cap_norm(vectors: np.ndarray, limit: float | np.ndarray) -> np.ndarray:
    """Scale each vector (last axis) down to Euclidean norm at most ``limit``."""
    norm = row_norm(vectors)[..., None]
    return vectors * np.minimum(1.0, limit / np.maximum(norm, 1e-12))
