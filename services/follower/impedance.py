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
    """Exact-discretised mass-spring-damper, applied per axis to arrays of any shape.

    mass [kg], damping [N s/m], stiffness [N/m]; all must be positive.
    """

    def __init__(self, mass: float, damping: float, stiffness: float) -> None:
        if min(mass, damping, stiffness) <= 0:
            raise ValueError("impedance mass, damping and stiffness must all be positive")
        self.mass, self.damping, self.stiffness = mass, damping, stiffness
        self._dt = -1.0
        self._phi = np.eye(2)
        self._gamma = np.zeros(2)

    def _coefficients(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        if dt != self._dt:
            aug = np.zeros((3, 3))
            aug[0, 1] = 1.0
            aug[1, 0] = -self.stiffness / self.mass
            aug[1, 1] = -self.damping / self.mass
            aug[1, 2] = 1.0 / self.mass
            e = expm(aug * dt)
            self._phi, self._gamma, self._dt = e[:2, :2], e[:2, 2], dt
        return self._phi, self._gamma

    def step(self, x: np.ndarray, v: np.ndarray, force: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] under constant ``force`` [N]: offset x [m], rate v [m/s]."""
        phi, gamma = self._coefficients(dt)
        x_new = phi[0, 0] * x + phi[0, 1] * v + gamma[0] * force
        v_new = phi[1, 0] * x + phi[1, 1] * v + gamma[1] * force
        return x_new, v_new

    def damping_ratio(self) -> float:
        """zeta = d / (2 sqrt(k m)); 1 is critical damping."""
        return self.damping / (2.0 * np.sqrt(self.stiffness * self.mass))
