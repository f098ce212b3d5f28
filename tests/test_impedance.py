"""The impedance link: exact response, critical damping, stability for any positive m, d, k, dt."""

from __future__ import annotations

import numpy as np
import pytest

from services.follower.impedance import ImpedanceLink, expm


def test_expm_matches_closed_form_rotation() -> None:
    theta = 2.5
    a = np.array([[0.0, -theta], [theta, 0.0]])
    np.testing.assert_allclose(expm(a), [[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]],
                               atol=1e-12)


def test_paper_parameters_are_critically_damped() -> None:
    assert ImpedanceLink(1.9, 12.6, 20.88).damping_ratio()[0] == pytest.approx(1.0, abs=0.01)


def test_step_response_matches_the_critically_damped_solution() -> None:
    m, k = 1.0, 4.0
    d = 2 * np.sqrt(k * m)  # critical: x(t) = F/k (1 - (1 + w t) e^{-w t}), w = 2
    link = ImpedanceLink(m, d, k)
    x, v = np.zeros(1), np.zeros(1)
    force, dt = np.array([8.0]), 0.05
    xs = []
    for _ in range(100):
        x, v = link.step(x, v, force, dt)
        xs.append(x[0])
    t = dt * np.arange(1, 101)
    exact = 2.0 * (1 - (1 + 2 * t) * np.exp(-2 * t))
    np.testing.assert_allclose(xs, exact, atol=1e-10)
    assert max(xs) <= 2.0 + 1e-12  # no overshoot


@pytest.mark.parametrize("m", [1e-3, 1.8, 1.9, 2.1, 1e3])
@pytest.mark.parametrize("d", [1e-3, 12.5, 12.8, 1e3])
@pytest.mark.parametrize("k", [1e-3, 20.8, 29.0, 1e4])
@pytest.mark.parametrize("dt", [1e-4, 0.01, 0.1, 1.0, 10.0])
def test_never_grows_for_any_positive_parameters(m: float, d: float, k: float, dt: float) -> None:
    link = ImpedanceLink(m, d, k)
    x, v = np.array([1.0]), np.array([0.0])
    energy0 = 0.5 * k * x[0] ** 2
    for _ in range(200):
        x, v = link.step(x, v, np.zeros(1), dt)
        assert np.isfinite(x).all() and np.isfinite(v).all()
    energy = 0.5 * k * x[0] ** 2 + 0.5 * m * v[0] ** 2
    assert energy <= energy0 * (1 + 1e-9)


def test_rejects_non_positive_parameters() -> None:
    with pytest.raises(ValueError, match="positive"):
        ImpedanceLink(1.0, 0.0, 1.0)


def test_each_link_in_a_batch_uses_its_own_parameters() -> None:
    batch = ImpedanceLink(np.array([1.0, 2.0]), np.array([4.0, 3.0]), np.array([4.0, 9.0]))
    x, v = np.ones((2, 3)), np.zeros((2, 3))
    xb, vb = batch.step(x, v, np.zeros((2, 3)), 0.05)
    for r, (m, d, k) in enumerate([(1.0, 4.0, 4.0), (2.0, 3.0, 9.0)]):
        xs, vs = ImpedanceLink(m, d, k).step(x[r:r + 1], v[r:r + 1], np.zeros((1, 3)), 0.05)
        np.testing.assert_array_equal(xb[r], xs[0])
        np.testing.assert_array_equal(vb[r], vs[0])
