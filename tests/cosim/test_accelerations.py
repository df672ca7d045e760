"""Accelerations of the implicit scheme on a linear interface problem with a closed-form answer.

The coupled contact problem of two linear sides and a linear penalty law is the fixed point
``F = k (d_free - G F)``, whose solution is ``F* = (I + k G)^-1 k d_free`` (linear algebra).
Known properties of the methods give the iteration counts asserted below.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.coupling.accel import (
    AitkenAcceleration,
    ConstantRelaxation,
    InterfaceNewton,
    IQNILSAcceleration,
)
from cosim.coupling.accel.iqn_ils import filtered_least_squares
from cosim.coupling.config import ACCELERATIONS
from cosim.coupling.flexibility import DenseFlexibility, InterfaceFlexibility


def _problem(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    G = (A @ A.T / n + np.eye(n)) * 1e-9  # SPD flexibility, m/N
    k = np.full(n, 1.1e9)  # N/m
    d_free = rng.uniform(1e-5, 1e-4, size=n)  # m
    exact = np.linalg.solve(np.eye(n) + k[:, None] * G, k * d_free)

    def H(F):
        return k * (d_free - G @ F)

    return G, k, H, exact


class _Linearisation:
    """``dh/dF = -diag(k) G`` of the test problem, in the scheme's linearisation protocol."""

    def __init__(self, G, k) -> None:
        self.flexibility, self.tangent = DenseFlexibility(G), k

    def solve(self, rhs):
        return self.flexibility.solve(self.tangent, rhs)

    def predict(self, displacement, change):
        return displacement - self.flexibility.matvec(change)


def _iterate(accel, H, x0, max_it=200, tol=1e-9, linearisation=None):
    x = x0
    for it in range(1, max_it + 1):
        h = H(x)
        if np.max(np.abs(h - x)) <= tol * np.max(np.abs(h)):
            return x, it
        x = accel.update(x, h, linearisation)
    raise AssertionError(f"no convergence in {max_it} iterations")


def test_newton_is_exact_in_one_update_for_a_linear_problem() -> None:
    G, k, H, exact = _problem(8)
    x, evaluations = _iterate(
        InterfaceNewton(), H, np.zeros(8), linearisation=_Linearisation(G, k)
    )
    # one update, then the evaluation that confirms it
    assert evaluations == 2
    np.testing.assert_allclose(x, exact, rtol=1e-12)


def test_iqn_ils_converges_within_n_plus_two_evaluations() -> None:
    # For a linear map, IQN-ILS reproduces the exact inverse Jacobian on the span of its n
    # secant columns (Degroote et al. 2009): exact after the (n+1)-th update at the latest.
    n = 5
    _, _, H, exact = _problem(n)
    x, evaluations = _iterate(IQNILSAcceleration(omega=0.1), H, np.zeros(n))
    assert evaluations <= n + 2
    np.testing.assert_allclose(x, exact, rtol=1e-8)


def test_aitken_is_exact_on_a_scalar_linear_problem() -> None:
    # Scalar linear map h = a - b x: the Aitken factor after one secant step is exactly
    # 1/(1+b), which lands on the fixed point (Irons & Tuck 1969).
    a, b = 3.0, 7.0
    x, evaluations = _iterate(AitkenAcceleration(0.1), lambda x: a - b * x, np.zeros(1))
    assert evaluations == 3
    np.testing.assert_allclose(x, [a / (1 + b)], rtol=1e-12)


def test_constant_relaxation_contracts_with_the_predicted_rate() -> None:
    # x_{k+1} - x* = (1 - w (1 + b)) (x_k - x*) for h = a - b x.
    a, b, w = 1.0, 0.5, 0.4
    accel = ConstantRelaxation(w)
    x = np.zeros(1)
    err = [abs(x[0] - a / (1 + b))]
    for _ in range(5):
        x = accel.update(x, a - b * x)
        err.append(abs(x[0] - a / (1 + b)))
    np.testing.assert_allclose(np.array(err[1:]) / np.array(err[:-1]), abs(1 - w * (1 + b)))


def test_qr_filter_drops_a_dependent_column() -> None:
    V = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, 1.0], [1.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    c, keep = filtered_least_squares(V, np.array([1.0, 1.0, 1.0, 0.0]), 1e-10)
    assert list(keep) == [0, 2]
    np.testing.assert_allclose(V[:, keep] @ c, -np.array([1.0, 1.0, 1.0, 0.0]), atol=1e-12)


@pytest.mark.parametrize("omega", [0.0, 1.5, -0.1])
def test_relaxation_factor_out_of_range_is_refused(omega: float) -> None:
    for cls, field in (
        (ConstantRelaxation, "relaxation"),
        (AitkenAcceleration, "relaxation"),
        (IQNILSAcceleration, "iqn_relaxation"),
    ):
        with pytest.raises(ValueError, match=rf"coupling\.{field} ="):
            cls(omega)


def test_every_scenario_name_has_a_class() -> None:
    from typing import get_args

    from cosim.scenario import Coupling

    names = get_args(Coupling.model_fields["acceleration"].annotation)
    assert set(names) == set(ACCELERATIONS)


def test_structured_flexibility_solves_like_the_dense_matrix() -> None:
    # Block-diagonal vehicle compliance (4 "cars" of 3 wheels) plus a bridge flexibility among
    # wheels of two of the cars: the structured solve must equal the dense one (linear algebra).
    rng = np.random.default_rng(3)
    n, size = 12, 3
    S = np.zeros((n, n))
    for c in range(0, n, size):
        B = rng.normal(size=(size, size))
        S[c : c + size, c : c + size] = (B @ B.T + size * np.eye(size)) * 1e-9
    active = np.array([2, 3, 4, 7])
    R = rng.normal(size=(active.size, active.size))
    g_rail = (R @ R.T + np.eye(active.size)) * 1e-9
    G = S.copy()
    G[np.ix_(active, active)] += g_rail
    tangent = rng.uniform(0.0, 2e9, size=n)
    rhs = rng.normal(size=n)
    flex = InterfaceFlexibility(S)
    flex.set_step(active, g_rail)
    expected = DenseFlexibility(G).solve(tangent, rhs)
    np.testing.assert_allclose(flex.solve(tangent, rhs), expected, rtol=1e-10)
    np.testing.assert_allclose(flex.matvec(rhs), G @ rhs, rtol=1e-12)


def test_iqn_ils_on_a_single_contact_keeps_at_most_one_column() -> None:
    # One wheel and a nonlinear law: several iterations, so more secant columns (1 x k) than
    # rows pile up; only one can be independent. The fixed point of h = a - b x - c x^3 is
    # the root of x + b x + c x^3 - a, found independently by Brent's method.
    from scipy.optimize import brentq

    a, b, c = 3.0, 2.0, 0.5
    root = brentq(lambda x: x + b * x + c * x**3 - a, 0.0, a)
    x, evaluations = _iterate(IQNILSAcceleration(0.1), lambda x: a - b * x - c * x**3, np.zeros(1))
    assert evaluations > 3  # the columns did outnumber the rows
    np.testing.assert_allclose(x, [root], rtol=1e-8)
