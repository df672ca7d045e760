"""Eigen analysis: frame-element frequencies against beam theory, and mode classification."""

from __future__ import annotations

import numpy as np
import pytest

from bridge_solver.assembly import ModelBuilder
from bridge_solver.eigen import eigen_report, modal_analysis, plot_modes, solve_eigen
from bridge_solver.elements.beam3d import FrameSection
from bridge_solver.errors import EigenError
from bridge_solver.model import BridgeModel
from bridge_solver.models.beams import simply_supported_beam

E, G, RHO = 2.1e11, 8.1e10, 7850.0


def _model(b: ModelBuilder, name: str = "test") -> BridgeModel:
    sys = b.assemble()
    return BridgeModel(
        name=name, K=sys.K, M=sys.M, rails=(), observation_points=(), length=1.0,
        damping_ratio=0.0, node_xyz=sys.node_xyz, node_dofs=sys.node_dofs,
        gravity_load=sys.gravity_load(),
    )  # fmt: skip


def _planar_beam(L: float, n: int, section: FrameSection, timoshenko: bool = False):
    b = ModelBuilder()
    x = np.linspace(0, L, n + 1)
    nodes = b.add_nodes(np.c_[x, 0 * x, 0 * x])
    b.add_frame_elements(nodes[:-1], nodes[1:], section, timoshenko=timoshenko)
    b.constraints.fix(nodes, (0, 1, 3, 5))  # vertical bending only: uz, ry
    return b, nodes


def test_cantilever_first_three_frequencies() -> None:
    # f_n = (beta_n L)^2 / (2 pi L^2) sqrt(EI / m), beta_n L = 1.8751, 4.6941, 7.8548
    # (Euler-Bernoulli clamped-free; Blevins 1979, table 8-1).
    L, A, I = 8.0, 0.01, 2.0e-5
    b, nodes = _planar_beam(L, 20, FrameSection(E=E, G=G, A=A, Iy=I, Iz=I, J=I, rho=RHO))
    b.constraints.fix(nodes[0], (2, 4))
    f, _ = solve_eigen(*(lambda s: (s.K, s.M))(b.assemble()), 3)
    beta = np.array([1.8751, 4.6941, 7.8548])
    closed = beta**2 / (2 * np.pi * L**2) * np.sqrt(E * I / (RHO * A))
    np.testing.assert_allclose(f, closed, rtol=5e-3)


def test_simply_supported_frame_and_modes_are_mass_normalised() -> None:
    # f_n = (n pi)^2 / (2 pi L^2) sqrt(EI / m) (Euler-Bernoulli pinned-pinned).
    L, A, I = 12.0, 0.02, 1.0e-4
    b, nodes = _planar_beam(L, 24, FrameSection(E=E, G=G, A=A, Iy=I, Iz=I, J=I, rho=RHO))
    b.constraints.fix(nodes[[0, -1]], (2,))
    sys = b.assemble()
    f, phi = solve_eigen(sys.K, sys.M, 3)
    n = np.arange(1, 4)
    closed = (n * np.pi) ** 2 / (2 * np.pi * L**2) * np.sqrt(E * I / (RHO * A))
    np.testing.assert_allclose(f, closed, rtol=5e-3)
    np.testing.assert_allclose(phi.T @ (sys.M @ phi), np.eye(3), atol=1e-10)


def test_timoshenko_deep_beam_against_timoshenko_theory() -> None:
    # Hinged-hinged Timoshenko beam (shear and rotary inertia), L/h = 4: for k = n pi / L,
    # (kGA k^2 - rho A w^2)(EI k^2 + kGA - rho I w^2) = (kGA k)^2 (Timoshenko 1921; Han,
    # Benaroya & Wei 1999, J. Sound Vib. 225(5) 935-988, hinged-hinged frequency equation).
    # Lower root. Euler-Bernoulli is 10-60 % higher here.
    L, h, w = 2.0, 0.5, 0.3
    A, I = w * h, w * h**3 / 12
    kappa = 5.0 / 6.0
    sec = FrameSection(E=E, G=G, A=A, Iy=I, Iz=I, J=I, rho=RHO, shear_factor=kappa)
    b, nodes = _planar_beam(L, 40, sec, timoshenko=True)
    b.constraints.fix(nodes[[0, -1]], (2,))
    sys = b.assemble()
    f, _ = solve_eigen(sys.K, sys.M, 3)
    kga = kappa * G * A
    closed = []
    for n in range(1, 4):
        k = n * np.pi / L
        # a w^4 + b w^2 + c = 0
        a = RHO * A * RHO * I
        bq = -(RHO * A * (E * I * k**2 + kga) + RHO * I * kga * k**2)
        c = kga * k**2 * (E * I * k**2 + kga) - (kga * k) ** 2
        w2 = (-bq - np.sqrt(bq**2 - 4 * a * c)) / (2 * a)
        closed.append(np.sqrt(w2) / (2 * np.pi))
    np.testing.assert_allclose(f, closed, rtol=5e-3)
    eb = (np.arange(1, 4) * np.pi) ** 2 / (2 * np.pi * L**2) * np.sqrt(E * I / (RHO * A))
    assert np.all(eb > 1.09 * np.asarray(closed))  # shear matters far beyond the tolerance


def _portal(h: float = 6.0, span: float = 10.0, top_mass: float = 2.0e4):
    """Columns along z at x = 0 and x = span, fixed at the base, a stiff girder along x.

    Columns: Iy (sway along x) = 4e-5, Iz (sway along y) = 1e-4, almost massless; the girder is
    rigid in comparison; the mass sits at the column tops.
    """
    b = ModelBuilder()
    z = np.linspace(0, h, 5)
    cols = [b.add_nodes(np.c_[0 * z + xc, 0 * z, z]) for xc in (0.0, span)]
    col = FrameSection(E=E, G=G, A=0.01, Iy=4.0e-5, Iz=1.0e-4, J=1.0e-4, rho=1e-3)
    for c in cols:
        b.add_frame_elements(c[:-1], c[1:], col)
        b.constraints.fix(c[0])
    xg = np.linspace(0, span, 5)[1:-1]
    inner = b.add_nodes(np.c_[xg, 0 * xg, 0 * xg + h])
    girder = np.concatenate([[cols[0][-1]], inner, [cols[1][-1]]])
    stiff = FrameSection(E=E, G=G, A=10.0, Iy=10.0, Iz=10.0, J=10.0, rho=1e-3)
    b.add_frame_elements(girder[:-1], girder[1:], stiff)
    b.add_point_masses([cols[0][-1], cols[1][-1]], top_mass / 2)
    return _model(b, "portal")


def test_portal_frame_sways_classified_and_closed_forms() -> None:
    # Massless columns, rigid girder, mass m at the top. Along x (in plane) the girder clamps
    # the column tops: k = 2 * 12 E Iy / h^3. Along y the column tops are free to rotate about x
    # (the girder's torsion does not restrain an equal rotation of both): k = 2 * 3 E Iz / h^3.
    # f = sqrt(k / m) / (2 pi) (Chopra, Dynamics of Structures, 2012, sec. 1.3).
    h, m = 6.0, 2.0e4
    res = modal_analysis(_portal(h, top_mass=m), 2)
    fx = np.sqrt(24 * E * 4.0e-5 / h**3 / m) / (2 * np.pi)
    fy = np.sqrt(6 * E * 1.0e-4 / h**3 / m) / (2 * np.pi)
    by_kind = dict(zip(res.kinds, res.frequencies_hz, strict=True))
    assert set(by_kind) == {"longitudinal sway", "lateral sway"}
    assert by_kind["longitudinal sway"] == pytest.approx(fx, rel=5e-3)
    assert by_kind["lateral sway"] == pytest.approx(fy, rel=5e-3)
    # a single-storey sway moves (nearly) the whole mass: effective mass ratio ~ 1
    i = res.kinds.index("lateral sway")
    assert res.effective_mass_ratio[i, 1] == pytest.approx(1.0, abs=1e-3)


def test_torsion_and_vertical_bending_kinds() -> None:
    # Clamped-free shaft: first torsion mode f = (1 / 4L) sqrt(G J / (rho Ip)) (Blevins 1979,
    # table 8-19, uniform shaft fixed-free): 100 Hz; first bending (beta L = 1.8751) 181 Hz and
    # second torsion 300 Hz, so mode 2 is vertical bending.
    L, Ip, J = 4.0, 0.2, 0.05
    b = ModelBuilder()
    x = np.linspace(0, L, 21)
    nodes = b.add_nodes(np.c_[x, 0 * x, 0 * x])
    sec = FrameSection(E=E, G=G, A=0.05, Iy=0.05, Iz=0.05, J=J, rho=RHO, Ip=Ip)
    b.add_frame_elements(nodes[:-1], nodes[1:], sec)
    b.constraints.fix(nodes[0])
    b.constraints.fix(nodes[1:], (0, 1, 5))  # leave torsion and vertical bending
    res = modal_analysis(_model(b), 2)
    assert res.kinds[0] == "torsion"
    assert res.frequencies_hz[0] == pytest.approx(np.sqrt(G * J / (RHO * Ip)) / (4 * L), rel=5e-3)
    assert res.kinds[1] == "vertical bending"


def test_eigen_report_and_plots(tmp_path) -> None:
    model = simply_supported_beam(20.0, 1.0e10, 1.0e4, n_elements=20)
    report = eigen_report(model, 3)
    assert [r["kind"] for r in report] == ["vertical bending"] * 3
    assert report[1]["participation"]["z"] == pytest.approx(0.0, abs=1e-10)  # antisymmetric
    # first mode of a pinned-pinned beam: effective mass Gamma_1^2 = 8 / pi^2 m L (Chopra 2012,
    # sec. 17.3: Gamma_n^2 = 8 m L / (n pi)^2 for odd n). The ratio in the report is to the mass
    # on free DOFs, so compare Gamma itself; 1 % covers the O((h/L)^2) support share.
    res = modal_analysis(model, 1)
    assert res.participation[0, 2] ** 2 == pytest.approx(8 / np.pi**2 * 1.0e4 * 20.0, rel=1e-2)
    files = plot_modes(model, modal_analysis(model, 2), tmp_path)
    assert [p.name for p in files] == ["mode_001.png", "mode_002.png"]
    with pytest.raises(EigenError, match="refusing to overwrite"):
        plot_modes(model, modal_analysis(model, 1), tmp_path)


def test_bad_mode_count() -> None:
    model = simply_supported_beam(20.0, 1.0e10, 1.0e4, n_elements=4)
    with pytest.raises(EigenError, match=r"n_modes = 100, must be in \[1, 7\]"):
        solve_eigen(model.K, model.M, 100)
    # CHOLMOD factorises K - sigma M as positive definite: a shift >= 0 is refused by name
    with pytest.raises(EigenError, match=r"use_cholmod=True needs sigma < 0"):
        solve_eigen(model.K, model.M, 2, sigma=0.0, use_cholmod=True)


def test_first_vertical_bending_of_a_modal_basis() -> None:
    # Simply supported beam: f1 = (pi / (2 L^2)) sqrt(EI / m) (Euler-Bernoulli closed form).
    from bridge_solver.eigen import classify_basis, first_vertical_bending_hz
    from bridge_solver.modal import compute_modes

    span, EI, m = 24.0, 5.0e10, 1.5e4
    model = simply_supported_beam(span, EI, m, n_elements=48)
    basis = compute_modes(model, max_modes=6)
    f1 = np.pi / (2 * span**2) * np.sqrt(EI / m)
    result = classify_basis(model, basis.frequencies_hz, basis.phi)
    assert first_vertical_bending_hz(result) == pytest.approx(f1, rel=5e-3)
    # a threshold no mode reaches gives None rather than a wrong mode
    assert first_vertical_bending_hz(result, min_ratio=1.01) is None


def _count_below(K, M, lam: float) -> int:
    """Eigenvalues of (K, M) below ``lam`` by Sylvester's law of inertia: the negative pivots of
    a symmetric LDL^T of K - lam M (SuperLU without row interchanges: U = D L^T)."""
    from scipy import sparse
    from scipy.sparse import linalg as sla

    lu = sla.splu(
        sparse.csc_matrix(K - lam * M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )  # fmt: skip
    assert np.array_equal(lu.perm_r, lu.perm_c)  # symmetric permutation: inertia is valid
    return int(np.sum(lu.U.diagonal() < 0))


def test_symmetric_superlu_shift_invert_matches_eigsh_and_misses_no_mode() -> None:
    # Independent reference: eigsh with its own factorisation (splu, COLAMD, partial pivoting)
    # on the 3-block frame viaduct with rails (13.5k DOFs); and a Sturm count (inertia of
    # K - lam M) between the last two modes, which any missed or repeated mode would change.
    from scipy.sparse import linalg as sla

    from bridge_solver.models.viaduct_frame import frame_viaduct

    model = frame_viaduct()
    K, M, k = model.K.tocsc(), model.M.tocsc(), 60
    f, phi = solve_eigen(K, M, k)
    sigma = -((2 * np.pi * 0.01) ** 2)  # solve_eigen's default shift
    w2_ref = np.sort(sla.eigsh(K, k=k, M=M, sigma=sigma, which="LM")[0])
    np.testing.assert_allclose(f, np.sqrt(w2_ref) / (2 * np.pi), rtol=1e-8)
    w2 = (2 * np.pi * f) ** 2
    assert _count_below(K, M, 0.5 * (w2[-2] + w2[-1])) == k - 1
    np.testing.assert_allclose(phi.T @ (M @ phi), np.eye(k), atol=1e-9)
    Kphi = K @ phi
    residual = np.linalg.norm(Kphi - (M @ phi) * w2, axis=0) / np.linalg.norm(Kphi, axis=0)
    assert residual.max() < 1e-8
