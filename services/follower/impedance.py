"""The virtual mass-spring-damper link ``m*ddx + d*dx + k*x = F``, discretised exactly.

Zero-order hold on the force: over a step dt the state ``s = (x, dx)`` evolves as
``s' = Phi s + Gamma F`` with ``Phi = expm(A dt)`` and ``Gamma = A^-1 (Phi - I) B``,
``A = [[0, 1], [-k/m, -d/m]]``, ``B = [0, 1/m]``. For positive m, d, k both eigenvalues of A
have negative real part, so ``|eig(Phi)| = exp(Re(lambda) dt) < 1`` for *every* dt > 0: the
scheme cannot blow up, whatever the step (explicit Euler does, which is what the paper's
Tables I-III show at d = 12.8 or m = 1.8). Both come from one exponential of the augmented
matrix ``[[A, B], [0, 0]] dt``.
"""

from __future__ import annotations

import numpy as np

COEFFICIENT_CACHE_SIZE = 256
"""Steps [s] whose discretisation a link keeps (a live follower's steps take a few hundred values, rounded to
``STEP_RESOLUTION_NS`` in services/follower/core.py; an offline run's one)."""


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with an 18-term Taylor series."""
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    scaled = a / (2.0**squarings)
    result = np.eye(len(a))
    term = np.eye(len(a))
    for i in range(1, 19):
        term = term @ scaled / i
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


class ImpedanceLink:
    """Exact-discretised mass-spring-damper, per axis, for R links with their own parameters.

    mass [kg], damping [N s/m], stiffness [N/m]: scalars or arrays of shape (R,), all positive.
    States and forces have shape (R, ...): the parameters of link r apply to row r.
    """

    def __init__(self, mass: float | np.ndarray, damping: float | np.ndarray, stiffness: float | np.ndarray) -> None:
        self.mass, self.damping, self.stiffness = (np.atleast_1d(np.asarray(v, dtype=float))
                                                   for v in (mass, damping, stiffness))
        if min(self.mass.min(), self.damping.min(), self.stiffness.min()) <= 0:
            raise ValueError("impedance mass, damping and stiffness must all be positive")
        self._coefficients_for: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _coefficients(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Phi (R, 2, 2) and Gamma (R, 2) for a step of ``dt`` [s], worked out once per distinct step."""
        kept = self._coefficients_for.get(dt)
        if kept is not None:
            return kept
        phi, gamma = np.zeros((len(self.mass), 2, 2)), np.zeros((len(self.mass), 2))
        for r, (m, d, k) in enumerate(zip(self.mass, self.damping, self.stiffness, strict=True)):
            aug = np.zeros((3, 3))
            aug[0, 1] = 1.0
            aug[1, 0] = -k / m
            aug[1, 1] = -d / m
            aug[1, 2] = 1.0 / m
            e = expm(aug * dt)
            phi[r], gamma[r] = e[:2, :2], e[:2, 2]
        if len(self._coefficients_for) >= COEFFICIENT_CACHE_SIZE:
            self._coefficients_for.clear()
        self._coefficients_for[dt] = (phi, gamma)
        return phi, gamma

    def step(self, x: np.ndarray, v: np.ndarray, force: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] under constant ``force`` [N]: offset x [m], rate v [m/s], shape (R, ...)."""
        phi, gamma = self._coefficients(dt)
        shape = (len(phi),) + (1,) * (x.ndim - 1)
        p00, p01, p10, p11 = (phi[:, i, j].reshape(shape) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
        g0, g1 = gamma[:, 0].reshape(shape), gamma[:, 1].reshape(shape)
        return p00 * x + p01 * v + g0 * force, p10 * x + p11 * v + g1 * force

    def damping_ratio(self) -> np.ndarray:
        """zeta = d / (2 sqrt(k m)) per link; 1 is critical damping."""
        return self.damping / (2.0 * np.sqrt(self.stiffness * self.mass))
