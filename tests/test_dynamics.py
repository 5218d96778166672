"""Exact discretisation of the CP / LIPM dynamics against the matrix exponential and a fine
numerical integration of eq. (3)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from workbench.model.dynamics import (
    cp_discrete,
    cp_of,
    lipm_discrete,
    lipm_discrete_xv,
    omega_of,
    propagate,
)

OMEGA = omega_of(9.81, 0.8)


@pytest.mark.parametrize("T", [0.001, 0.005, 0.01, 0.04, 0.08, 0.32])
def test_discretisation_matches_matrix_exponential(T):
    # continuous (x, xi) system of eqs. (7)-(8) with input p, augmented to exponentiate once
    Ac = np.array([[-OMEGA, OMEGA, 0.0], [0.0, OMEGA, -OMEGA], [0.0, 0.0, 0.0]])
    E = expm(Ac * T)
    Ad, Bd = lipm_discrete(OMEGA, T)
    np.testing.assert_allclose(Ad, E[:2, :2], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, E[:2, 2], rtol=1e-12, atol=1e-14)
    a, b = cp_discrete(OMEGA, T)  # eq. (11)
    assert a == pytest.approx(E[1, 1], rel=1e-13)
    assert b == pytest.approx(E[1, 2], rel=1e-12)


@pytest.mark.parametrize("T", [0.001, 0.02, 0.3])
def test_xv_discretisation_matches_matrix_exponential(T):
    # eq. (3) as a first-order system in (x, x', p) with p constant: the state matrix
    # [[0, 1, 0], [omega^2, 0, -omega^2], [0, 0, 0]]
    omega = omega_of(9.81, 0.87)
    Ac = np.array([[0.0, 1.0, 0.0], [omega**2, 0.0, -omega**2], [0.0, 0.0, 0.0]])
    E = expm(Ac * T)
    Ad, Bd = lipm_discrete_xv(omega, T)
    assert np.allclose(Ad, E[:2, :2], rtol=1e-12, atol=1e-14)
    assert np.allclose(Bd, E[:2, 2], rtol=1e-12, atol=1e-14)
    # and it is the (x, xi) step of lipm_discrete seen through xi = x + x'/omega (eq. 6)
    A2, B2 = lipm_discrete(omega, T)
    C = np.array([[1.0, 0.0], [1.0, 1.0 / omega]])          # (x, x') -> (x, xi)
    assert np.allclose(C @ Ad, A2 @ C, atol=1e-12)
    assert np.allclose(C @ Bd, B2, atol=1e-12)


def test_propagation_matches_fine_integration_of_lipm():
    # the LIPM x'' = omega^2 (x - p) (eq. 3) integrated with a tight RK45 under a constant ZMP
    x0, xd0, p, T = np.array([0.01, -0.02]), np.array([0.3, 0.1]), np.array([0.05, 0.02]), 0.37

    def f(_, s):
        return np.concatenate([s[2:], OMEGA**2 * (s[:2] - p)])

    sol = solve_ivp(f, (0, T), np.concatenate([x0, xd0]), rtol=1e-12, atol=1e-13)
    xT, xdT = sol.y[:2, -1], sol.y[2:, -1]
    x, xi = propagate(OMEGA, x0, cp_of(x0, xd0, OMEGA), p, T)
    np.testing.assert_allclose(x, xT, atol=1e-10)
    np.testing.assert_allclose(xi, cp_of(xT, xdT, OMEGA), atol=1e-10)


def test_cp_solution_eq22_moves_away_from_zmp_on_a_line():
    p, xi0 = np.array([0.1, 0.0]), np.array([0.12, 0.01])
    _, xi = propagate(OMEGA, xi0, xi0, p, np.array([[0.1], [0.2], [0.3]]))
    d = xi - p
    # collinear with xi0 - p and growing like e^{omega t}
    assert np.allclose(d[:, 0] * (xi0 - p)[1] - d[:, 1] * (xi0 - p)[0], 0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1) / np.linalg.norm(xi0 - p),
                               np.exp(OMEGA * np.array([0.1, 0.2, 0.3])))
