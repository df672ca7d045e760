"""Tests of the incompatible-mode brick: patch test, rigid modes, mass, bending without locking."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse
from scipy.linalg import eigh

from bridge_solver.elements.hex8 import NODE_XI, hex8_mass, hex8_stiffness, hex8_volume
from bridge_solver.errors import ElementError

E, NU, RHO = 30e9, 0.2, 2500.0


def _grid(nx: int, ny: int, nz: int, lx: float, ly: float, lz: float):
    """Structured brick mesh of a box [0,lx]x[-ly/2,ly/2]x[-lz/2,lz/2]: nodes (n,3), conn (e,8)."""
    xs = np.linspace(0.0, lx, nx + 1)
    ys = np.linspace(-ly / 2, ly / 2, ny + 1)
    zs = np.linspace(-lz / 2, lz / 2, nz + 1)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(nodes.shape[0]).reshape(nx + 1, ny + 1, nz + 1)
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    offs = ((NODE_XI + 1) / 2).astype(int)
    conn = np.stack([idx[i + a, j + b, k + c] for a, b, c in offs], axis=1)
    return nodes, conn


def _assemble(nodes, conn, ke):
    dofs = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), 24)
    rows = np.repeat(dofs, 24, axis=1).ravel()
    cols = np.tile(dofs, (1, 24)).ravel()
    n = 3 * len(nodes)
    return sparse.coo_matrix((ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def _distorted_element() -> np.ndarray:
    """A general (non-parallelepiped) hexahedron, reproducible."""
    rng = np.random.default_rng(7)
    x = (NODE_XI * np.array([0.8, 0.5, 0.4]) + rng.uniform(-0.12, 0.12, (8, 3)))[None]
    return x


def test_rigid_body_modes_cost_no_energy() -> None:
    # A free element has exactly 6 zero-energy modes (3 translations, 3 rotations) and none else:
    # the condensed incompatible modes add no spurious mechanism.
    for incompatible in (True, False):
        k = hex8_stiffness(_distorted_element(), E, NU, incompatible=incompatible)[0]
        np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-6 * np.abs(k).max())
        lam = np.linalg.eigvalsh(k)
        assert np.all(np.abs(lam[:6]) < 1e-9 * lam[-1])
        assert lam[6] > 1e-4 * lam[-1]


def test_single_element_constant_strain_energy_is_exact() -> None:
    # A linear displacement field u = A x has constant strain; the strain energy of the element
    # must equal 1/2 eps:D:eps * V exactly (Taylor, Beresford & Wilson 1976 correction: the
    # incompatible modes stay unexcited on a distorted element).
    x = _distorted_element()
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3)) * 1e-4
    u = (x[0] @ a.T).ravel()
    eps = np.array(
        [a[0, 0], a[1, 1], a[2, 2], a[1, 2] + a[2, 1], a[0, 2] + a[2, 0], a[0, 1] + a[1, 0]]
    )
    lam_, mu = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))
    d = np.diag([mu] * 6)
    d[:3, :3] += lam_
    d[[0, 1, 2], [0, 1, 2]] += mu
    exact = 0.5 * eps @ d @ eps * hex8_volume(x)[0]
    k = hex8_stiffness(x, E, NU)[0]
    assert 0.5 * u @ k @ u == pytest.approx(exact, rel=1e-10)


def test_patch_test_distorted_mesh() -> None:
    # Irons patch test: a 2x2x2 patch with the inner node moved; prescribe a linear field on the
    # boundary nodes, solve for the inner node: it must take the linear field exactly.
    nodes, conn = _grid(2, 2, 2, 2.0, 2.0, 2.0)
    inner = 13
    assert np.allclose(nodes[inner], [1.0, 0.0, 0.0])
    nodes = nodes.copy()
    nodes[inner] += [0.17, -0.11, 0.08]
    k = _assemble(nodes, conn, hex8_stiffness(nodes[conn], E, NU))
    a = np.array([[1.0, 0.3, -0.2], [0.5, -0.7, 0.1], [0.2, 0.4, 0.9]]) * 1e-3
    u_exact = (nodes @ a.T + [1e-3, 2e-3, -1e-3]).ravel()
    free = np.arange(3 * inner, 3 * inner + 3)
    fixed = np.setdiff1d(np.arange(u_exact.size), free)
    kff = k[free][:, free].toarray()
    kfc = k[free][:, fixed]
    u_inner = np.linalg.solve(kff, -kfc @ u_exact[fixed])
    np.testing.assert_allclose(u_inner, u_exact[free], rtol=1e-10, atol=1e-16)


def test_mass_sums_to_rho_times_volume() -> None:
    x = _distorted_element()
    m = hex8_mass(x, RHO)[0]
    # Rigid translation in x: u^T M u = total mass (rho * V).
    ux = np.zeros(24)
    ux[0::3] = 1.0
    assert ux @ m @ ux == pytest.approx(RHO * hex8_volume(x)[0], rel=1e-12)
    # Box of known volume: 0.3 x 0.4 x 0.5.
    box = ((NODE_XI + 1) / 2 * [0.3, 0.4, 0.5])[None]
    assert hex8_volume(box)[0] == pytest.approx(0.06, rel=1e-12)


def _timoshenko_ss(n: int, L: float, b: float, h: float) -> float:
    """Bending frequency (Hz) of mode n of a simply supported Timoshenko beam bending in h.

    Frequency equation with rotary inertia and shear (e.g. Han, Benaroya & Wei 1999, JSV 225,
    935-988, eq. for the pinned-pinned Timoshenko beam), Cowper's (1966) shear coefficient
    for a rectangle k = 10 (1 + nu) / (12 + 11 nu).
    """
    a_, i_ = b * h, b * h**3 / 12
    g = E / (2 * (1 + NU))
    kap = 10 * (1 + NU) / (12 + 11 * NU)
    q = n * np.pi / L
    c2 = RHO**2 * i_ / (kap * g)
    c1 = RHO * a_ + RHO * i_ * q**2 * (1 + E / (kap * g))
    c0 = E * i_ * q**4
    w2 = (c1 - np.sqrt(c1**2 - 4 * c2 * c0)) / (2 * c2)
    return float(np.sqrt(w2) / (2 * np.pi))


def _ss_beam_vertical_frequencies(incompatible: bool, nx: int = 24) -> np.ndarray:
    """First two vertical bending frequencies of a simply supported solid beam, 2x2 elements over
    the cross-section. Supports: uy, uz = 0 on the mid-height line of both end faces, ux = 0 on
    that line at x = 0 only."""
    L, b, h = 6.0, 0.3, 0.3
    nodes, conn = _grid(nx, 2, 2, L, b, h)
    xyz = nodes[conn]
    k = _assemble(nodes, conn, hex8_stiffness(xyz, E, NU, incompatible=incompatible))
    m = _assemble(nodes, conn, hex8_mass(xyz, RHO))
    line = np.isclose(nodes[:, 2], 0.0)
    ends = line & (np.isclose(nodes[:, 0], 0.0) | np.isclose(nodes[:, 0], L))
    fixed = np.concatenate(
        [
            3 * np.flatnonzero(ends) + 1,
            3 * np.flatnonzero(ends) + 2,
            3 * np.flatnonzero(line & np.isclose(nodes[:, 0], 0.0)),
        ]
    )
    free = np.setdiff1d(np.arange(3 * len(nodes)), fixed)
    w2, v = eigh(k[free][:, free].toarray(), m[free][:, free].toarray(), subset_by_index=[0, 11])
    full = np.zeros((3 * len(nodes), v.shape[1]))
    full[free] = v
    uy = np.abs(full[1::3]).sum(axis=0)
    uz = np.abs(full[2::3]).sum(axis=0)
    ux = np.abs(full[0::3]).sum(axis=0)
    vertical = (uz > 2 * uy) & (uz > ux)
    return np.sqrt(np.abs(w2[vertical])) / (2 * np.pi)


def test_bending_without_locking_matches_timoshenko() -> None:
    # Slender square beam L/h = 20 meshed 24 x 2 x 2 (96 bricks): the incompatible-mode brick gets
    # the first two bending frequencies within 2 % of the closed form; the plain trilinear brick
    # on the same mesh is more than 10 % too stiff (shear locking), and on a coarser 8 x 2 x 2
    # mesh almost twice too stiff while the incompatible-mode brick stays within 10 %.
    f_ref = np.array([_timoshenko_ss(n, 6.0, 0.3, 0.3) for n in (1, 2)])
    f_qm6 = _ss_beam_vertical_frequencies(incompatible=True)[:2]
    f_q8 = _ss_beam_vertical_frequencies(incompatible=False)[:2]
    np.testing.assert_allclose(f_qm6, f_ref, rtol=0.02)
    assert np.all(f_q8 > 1.10 * f_ref)
    f_qm6_coarse = _ss_beam_vertical_frequencies(incompatible=True, nx=8)[:2]
    f_q8_coarse = _ss_beam_vertical_frequencies(incompatible=False, nx=8)[:2]
    np.testing.assert_allclose(f_qm6_coarse, f_ref, rtol=0.10)
    assert np.all(f_q8_coarse > 1.8 * f_ref)


def test_bad_input_is_named() -> None:
    with pytest.raises(ElementError, match=r"shape \(n_elem, 8, 3\)"):
        hex8_stiffness(np.zeros((2, 4, 3)), E, NU)
    with pytest.raises(ElementError, match="nu must lie"):
        hex8_stiffness(_distorted_element(), E, 0.5)
    inverted = _distorted_element()[:, [4, 5, 6, 7, 0, 1, 2, 3]]
    with pytest.raises(ElementError, match="non-positive Jacobian"):
        hex8_mass(inverted, RHO)
