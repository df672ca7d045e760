"""HHT-alpha against its published properties and exact SDOF solutions.

Sources: Hilber, Hughes & Taylor, Earthquake Eng. Struct. Dyn. 5 (1977) 283-292 (spectral radius
(1+alpha)/(1-alpha) at omega dt -> infinity, unconditional stability, second order); Chopra,
*Dynamics of Structures*, eq. 2.2.4 (damped free vibration) and eq. 2.2.8 (logarithmic decrement
delta = 2 pi zeta / sqrt(1 - zeta^2)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy import sparse

from bridge_solver.errors import IntegratorError
from bridge_solver.hht import DiagonalHHT, HHTParameters, SparseHHT

ALPHAS = [0.0, -0.05, -0.1, -1.0 / 3.0]


@pytest.mark.parametrize("alpha", [0.1, -0.34, math.nan, "0"])
def test_alpha_outside_range_is_rejected_with_its_value(alpha: object) -> None:
    with pytest.raises(IntegratorError, match=r"HHT alpha = .*, must be a number in \[-1/3, 0\]"):
        HHTParameters(alpha)  # type: ignore[arg-type]


def test_coefficients_follow_the_alpha_family() -> None:
    # Definitions of HHT (1977): gamma = (1 - 2 alpha)/2, beta = (1 - alpha)^2/4.
    p = HHTParameters(-0.1)
    assert p.gamma == pytest.approx(0.6, rel=1e-15)
    assert p.beta == pytest.approx(0.3025, rel=1e-15)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.inf])
def test_bad_time_step_is_rejected(dt: float) -> None:
    with pytest.raises(IntegratorError, match="time step dt"):
        DiagonalHHT(HHTParameters(0.0), dt, np.array([1.0]), 0.0)


@pytest.mark.parametrize(("alpha", "tol"), [(0.0, 1e-9), (-0.05, 1e-9), (-0.1, 1e-9), (-0.3, 1e-9),
                                             (-1.0 / 3.0, 1e-3)])
def test_spectral_radius_at_infinite_frequency(alpha: float, tol: float) -> None:
    # HHT (1977): rho_inf = (1 + alpha)/(1 - alpha). The eigenvalues of the implemented
    # amplification matrix approach it as O(1/(omega dt)^2), ~1e-12 at omega dt = 1e6. At
    # alpha = -1/3 all three roots meet at 1/2 (a triple root), whose perturbation is
    # O((omega dt)^(-2/3)) ~ 1e-4 at 1e6: hence the wider tolerance there.
    integ = DiagonalHHT(HHTParameters(alpha), 1.0, np.array([1e6]), 0.0)
    rho = np.abs(np.linalg.eigvals(integ.amplification[0])).max()
    assert rho == pytest.approx((1 + alpha) / (1 - alpha), abs=tol)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_unconditionally_stable(alpha: float) -> None:
    # HHT (1977): spectral radius <= 1 for every omega dt when -1/3 <= alpha <= 0.
    omega_dt = np.logspace(-3, 4, 200)
    integ = DiagonalHHT(HHTParameters(alpha), 1.0, omega_dt, 0.0)
    rho = np.abs(np.linalg.eigvals(integ.amplification)).max(axis=1)
    assert np.all(rho <= 1.0 + 1e-12)


def _exact_free(t: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    """Chopra eq. 2.2.4: u(0) = 1, v(0) = 0."""
    wd = omega * math.sqrt(1 - zeta**2)
    return np.exp(-zeta * omega * t) * (np.cos(wd * t) + zeta * omega / wd * np.sin(wd * t))


def _run_sdof(alpha: float, dt: float, n: int, omega: float, zeta: float) -> np.ndarray:
    integ = DiagonalHHT(HHTParameters(alpha), dt, np.array([omega]), zeta)
    state = np.array([[1.0], [0.0], [-(omega**2)]])  # a0 from the equation of motion
    zero = np.zeros(1)
    out = [1.0]
    for _ in range(n):
        state = integ.step(state, zero, zero)
        out.append(state[0, 0])
    return np.array(out)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_second_order_on_damped_sdof(alpha: float) -> None:
    # Global error of a second-order scheme ~ C dt^2: halving dt divides it by 4 (the O(dt^3)
    # remainder at omega dt = 2 pi/400 moves the ratio by ~1 %, hence the +-0.2 band).
    omega, zeta, t_end = 2 * math.pi, 0.05, 3.0
    errs = []
    for n in (1200, 2400):
        dt = t_end / n
        u = _run_sdof(alpha, dt, n, omega, zeta)
        errs.append(np.abs(u - _exact_free(np.arange(n + 1) * dt, omega, zeta)).max())
    assert errs[0] / errs[1] == pytest.approx(4.0, abs=0.2)


def test_free_decay_log_decrement_gives_the_damping_ratio() -> None:
    # Chopra eq. 2.2.8: delta = ln(u_i/u_{i+j})/j, zeta = delta / sqrt(4 pi^2 + delta^2).
    omega, zeta = 2 * math.pi, 0.03
    dt = 1.0 / 2000
    u = _run_sdof(0.0, dt, 20000, omega, zeta)
    i = np.flatnonzero((u[1:-1] > u[:-2]) & (u[1:-1] >= u[2:]) & (u[1:-1] > 0)) + 1
    # parabolic refinement of each sampled peak value
    a, b, c = u[i - 1], u[i], u[i + 1]
    peaks = b - 0.25 * (a - c) ** 2 / (a - 2 * b + c)
    j = len(peaks) - 1
    assert j >= 8
    delta = math.log(peaks[0] / peaks[-1]) / j
    assert delta / math.sqrt(4 * math.pi**2 + delta**2) == pytest.approx(zeta, abs=1e-3)


def test_sparse_and_diagonal_integrators_agree_on_uncoupled_oscillators() -> None:
    # Two independent code paths (LU solve vs precomputed transition) of the same formulas.
    omega = np.array([3.0, 40.0, 900.0])
    zeta = np.array([0.02, 0.05, 0.1])
    p = HHTParameters(-0.1)
    dt = 1e-3
    diag = DiagonalHHT(p, dt, omega, zeta)
    C, K = sparse.diags(2 * zeta * omega), sparse.diags(omega**2)
    full = SparseHHT(p, dt, sparse.identity(3), C, K)
    rng = np.random.default_rng(1)
    state = rng.normal(size=(3, 3))
    u, v, a = state
    for _ in range(50):
        f0, f1 = rng.normal(size=3), rng.normal(size=3)
        state = diag.step(state, f0, f1)
        u, v, a = full.step(u, v, a, f0, f1)
    np.testing.assert_allclose(np.stack([u, v, a]), state, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        full.displacement_per_load(np.eye(3)).diagonal(), diag.flexibility, rtol=1e-14
    )


def test_sparse_hht_second_order_on_coupled_two_dof_system() -> None:
    # Exact undamped response via the generalised eigenproblem (independent: scipy.linalg.eigh).
    M = np.array([[2.0, 0.0], [0.0, 1.0]])
    K = np.array([[600.0, -200.0], [-200.0, 200.0]])
    lam, phi = scipy.linalg.eigh(K, M)
    w = np.sqrt(lam)
    u0 = np.array([0.01, -0.02])
    q0 = phi.T @ M @ u0

    def exact(t: np.ndarray) -> np.ndarray:
        return (phi @ (q0[:, None] * np.cos(w[:, None] * t[None, :]))).T

    t_end = 1.0
    errs = []
    for n in (1000, 2000):
        dt = t_end / n
        Ms, Cs, Ks = sparse.csr_matrix(M), sparse.csr_matrix((2, 2)), sparse.csr_matrix(K)
        integ = SparseHHT(HHTParameters(-0.05), dt, Ms, Cs, Ks)
        u, v, a = u0.copy(), np.zeros(2), np.linalg.solve(M, -K @ u0)
        hist = [u]
        zero = np.zeros(2)
        for _ in range(n):
            u, v, a = integ.step(u, v, a, zero, zero)
            hist.append(u)
        errs.append(np.abs(np.array(hist) - exact(np.arange(n + 1) * dt)).max())
    assert errs[0] / errs[1] == pytest.approx(4.0, abs=0.2)


def test_sparse_hht_rejects_mismatched_matrices() -> None:
    with pytest.raises(IntegratorError, match=r"matrix C has shape \(3, 3\), expected \(2, 2\)"):
        eye2, eye3 = sparse.identity(2), sparse.identity(3)
        SparseHHT(HHTParameters(0.0), 1e-3, eye2, eye3, eye2)
