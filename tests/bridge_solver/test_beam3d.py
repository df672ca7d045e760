"""Frame element: closed-form stiffness, mass and rigid-body properties."""

from __future__ import annotations

import numpy as np
import pytest

from bridge_solver.elements.beam3d import (
    FrameSection,
    frame_element_matrices,
    frame_rotation,
    point_mass_matrices,
    winkler_foundation_matrices,
)
from bridge_solver.errors import ElementError

SECTION = FrameSection(
    E=2.1e11, G=8.1e10, A=0.02, Iy=3.0e-4, Iz=1.2e-4, J=5.0e-5, rho=7850.0, Asy=0.015, Asz=0.012
)


def _random_elements(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xi = rng.uniform(-5, 5, (n, 3))
    xj = xi + rng.uniform(-3, 3, (n, 3))
    return xi, xj


def _rigid_modes(xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
    """The six rigid-body motions of each element, shape (n, 12, 6) (kinematics of a rigid body)."""
    n = len(xi)
    modes = np.zeros((n, 12, 6))
    for node, x in enumerate((xi, xj)):
        o = 6 * node
        for a in range(3):
            modes[:, o + a, a] = 1.0
            modes[:, o + 3 + a, 3 + a] = 1.0
        # u = theta x r for unit rotations about x, y, z
        for a in range(3):
            e = np.zeros(3)
            e[a] = 1.0
            modes[:, o : o + 3, 3 + a] = np.cross(e, x)
    return modes


@pytest.mark.parametrize("timoshenko", [False, True])
def test_rigid_body_motions_cost_no_strain_energy(timoshenko: bool) -> None:
    # Any rigid motion of a free element must give zero nodal forces (K r = 0).
    xi, xj = _random_elements(20)
    K, _ = frame_element_matrices(xi, xj, SECTION, timoshenko=timoshenko)
    r = _rigid_modes(xi, xj)
    forces = np.einsum("nij,njk->nik", K, r)
    assert np.abs(forces).max() < 1e-8 * np.abs(K).max()


@pytest.mark.parametrize("timoshenko", [False, True])
def test_mass_sums_to_member_mass_in_every_direction(timoshenko: bool) -> None:
    # r_d^T M r_d for a unit translation d must equal rho A L (member mass).
    xi, xj = _random_elements(15, seed=1)
    _, M = frame_element_matrices(xi, xj, SECTION, timoshenko=timoshenko)
    L = np.linalg.norm(xj - xi, axis=1)
    r = _rigid_modes(xi, xj)[:, :, :3]
    mass = np.einsum("nid,nij,njd->nd", r, M, r)
    np.testing.assert_allclose(mass, (7850.0 * 0.02 * L)[:, None] * np.ones(3), rtol=1e-12)


def test_torsional_rotary_inertia_is_rho_ip_l() -> None:
    # A unit rigid rotation about the element axis has kinetic inertia rho * Ip * L (Ip = Iy + Iz).
    _, M = frame_element_matrices([[0, 0, 0]], [[4.0, 0, 0]], SECTION)
    r = np.zeros(12)
    r[[3, 9]] = 1.0
    assert r @ M[0] @ r == pytest.approx(7850.0 * (3.0e-4 + 1.2e-4) * 4.0, rel=1e-12)


def test_matrices_are_symmetric_and_mass_positive_definite() -> None:
    xi, xj = _random_elements(10, seed=2)
    K, M = frame_element_matrices(xi, xj, SECTION, timoshenko=True)
    np.testing.assert_allclose(K, K.transpose(0, 2, 1), atol=1e-6 * np.abs(K).max())
    assert np.all(np.linalg.eigvalsh(M) > 0)


def _cantilever_tip(K: np.ndarray, load: np.ndarray) -> np.ndarray:
    """Solve a one-element cantilever clamped at node i for a tip load (6,)."""
    return np.linalg.solve(K[6:, 6:], load)


def test_axial_torsion_and_bending_stiffness_closed_forms() -> None:
    # Cantilever along x, length L: u = PL/EA, phi = TL/GJ, w = PL^3/3EI (Euler-Bernoulli),
    # v = PL^3/3EIz; Timoshenko adds PL/(G As) (Timoshenko & Gere, Mechanics of Materials).
    L, P = 3.0, 1.0e4
    K, _ = frame_element_matrices([[0, 0, 0]], [[L, 0, 0]], SECTION)
    u = _cantilever_tip(K[0], np.array([P, 0, 0, 0, 0, 0]))
    assert u[0] == pytest.approx(P * L / (2.1e11 * 0.02), rel=1e-12)
    u = _cantilever_tip(K[0], np.array([0, 0, 0, P, 0, 0]))
    assert u[3] == pytest.approx(P * L / (8.1e10 * 5.0e-5), rel=1e-12)
    u = _cantilever_tip(K[0], np.array([0, 0, P, 0, 0, 0]))
    assert u[2] == pytest.approx(P * L**3 / (3 * 2.1e11 * 3.0e-4), rel=1e-12)
    assert u[4] == pytest.approx(-P * L**2 / (2 * 2.1e11 * 3.0e-4), rel=1e-12)  # ry = -dw/dx
    u = _cantilever_tip(K[0], np.array([0, P, 0, 0, 0, 0]))
    assert u[1] == pytest.approx(P * L**3 / (3 * 2.1e11 * 1.2e-4), rel=1e-12)
    assert u[5] == pytest.approx(P * L**2 / (2 * 2.1e11 * 1.2e-4), rel=1e-12)  # rz = dv/dx
    Kt, _ = frame_element_matrices([[0, 0, 0]], [[L, 0, 0]], SECTION, timoshenko=True)
    u = _cantilever_tip(Kt[0], np.array([0, 0, P, 0, 0, 0]))
    expected = P * L**3 / (3 * 2.1e11 * 3.0e-4) + P * L / (8.1e10 * 0.012)
    assert u[2] == pytest.approx(expected, rel=1e-12)


def test_rotated_element_gives_the_same_tip_deflection() -> None:
    # Rotating the member and its load rigidly must rotate the answer (frame invariance).
    L, P = 2.5, 1.0e3
    d = np.array([1.0, 2.0, 2.0]) / 3.0
    ref = np.array([0.0, 1.0, -1.0])
    K, _ = frame_element_matrices([[0, 0, 0]], [L * d], SECTION, ref_vector=ref)
    R, _ = frame_rotation([[0, 0, 0]], [L * d], ref)
    ez = R[0, 2]
    u = _cantilever_tip(K[0], np.concatenate([P * ez, np.zeros(3)]))
    assert u[:3] @ ez == pytest.approx(P * L**3 / (3 * 2.1e11 * 3.0e-4), rel=1e-10)


def test_winkler_foundation_total_stiffness_is_k_times_length() -> None:
    # A uniform unit settlement of a beam on springs k per m must be resisted by k L in total.
    L, k = 1.5, 1.0e8
    Kf = winkler_foundation_matrices([[0, 0, 0]], [[L, 0, 0]], k)[0]
    r = np.zeros(12)
    r[[2, 8]] = 1.0
    assert r @ Kf @ r == pytest.approx(k * L, rel=1e-12)


def test_point_mass_diagonal() -> None:
    M = point_mass_matrices([10.0, 20.0], Ixx=1.0, Iyy=2.0, Izz=3.0)
    np.testing.assert_allclose(np.diagonal(M[1]), [20, 20, 20, 1, 2, 3])


def test_bad_inputs_name_the_field() -> None:
    bad = FrameSection(E=2.1e11, G=8.1e10, A=[0.01, -1.0], Iy=1, Iz=1, J=1, rho=1)
    with pytest.raises(ElementError, match=r"section\.A\[1\] = -1\.0"):
        frame_element_matrices([[0, 0, 0], [1, 0, 0]], [[1, 0, 0], [2, 0, 0]], bad)
    with pytest.raises(ElementError, match="zero length"):
        frame_element_matrices([[0, 0, 0]], [[0, 0, 0]], SECTION)
    with pytest.raises(ElementError, match="parallel to its axis"):
        frame_element_matrices([[0, 0, 0]], [[1, 0, 0]], SECTION, ref_vector=[2, 0, 0])
