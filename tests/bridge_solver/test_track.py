"""The track structure (bridge_solver.models.track, bridge_solver.tracked) against closed forms.

References, each independent of the finite-element code:
- a rail on equidistant discrete elastic supports: the exact static deflection under a load
  above a support (the Fourier integral over one Brillouin zone, derived in
  :func:`discrete_support_deflection`), and the periodic-support dispersion (Mead, "Free wave
  propagation in periodically supported, infinite beams", J. Sound Vib. 11 (1970) 181-197):
  the pad resonance (Bloch phase 0) from the beam equation's 3 x 3 determinant, and the
  pinned-pinned frequency (phase pi) (pi/a)^2 sqrt(EI/m) / (2 pi), which no pad stiffness moves;
- a beam on a two-layer elastic foundation (rail, pads, slab beam, mortar): the static deflection
  under a point load by the Fourier integral of the two coupled beam equations;
- the moving load on a beam on an elastic foundation (Kenney, J. Appl. Mech. 21 (1954) 359-364;
  Fryba, *Vibration of Solids and Structures under Moving Loads*, 3rd ed. 1999, ch. 16): the
  undamped steady-state deflection under the load w(v) = P / (2 sqrt(k) sqrt(2 sqrt(EI k) -
  m v^2)), i.e. w(v)/w(0) = 1/sqrt(1 - (v/v_cr)^2) with v_cr = (4 k EI / m^2)^(1/4).
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
import scipy.linalg
from scipy import integrate, optimize, sparse
from scipy.sparse import linalg as spla

from bridge_solver.model import BridgeModel, RailLine
from bridge_solver.models.track import BallastSpec, SlabSpec, TrackSpec, beam_matrices, build_track
from bridge_solver.tracked import TrackedStepper

EI = 2.1e11 * 3.09e-5  # the reference rail, N m^2
HAVE_GCC = shutil.which("gcc") is not None or shutil.which("cc") is not None
MASS = 60.8  # kg/m


def rigid_bed(length: float, rails: int = 1) -> BridgeModel:
    """A 'bridge' whose rail lines are fixed: the track's bed springs act on rigid ground."""
    x = np.array([0.0, length])
    lines = tuple(
        RailLine(f"r{i}", 0.0, x, np.array([-1, -1]), np.array([-1, -1])) for i in range(rails)
    )
    one = sparse.identity(1, format="csr")
    return BridgeModel("rigid bed", one, one, lines, (), length, 0.0, np.zeros((1, 3)),
                       -np.ones((1, 6), dtype=np.int64), np.zeros(1))  # fmt: skip


def on_rigid_bed(spec: TrackSpec, length: float, dt: float = 1e-3, alpha: float = 0.0):
    model = rigid_bed(length)
    track = build_track(model, spec)
    one = sparse.identity(1, format="csr")
    bed = sparse.csr_matrix((track.bed_dof.size, 1))
    return TrackedStepper("bed", one, 0 * one, one, bed, np.zeros((0, 1)), track, dt, alpha,
                          kind="full")  # fmt: skip


def sleepers(kp: float, kb: float, a: float) -> TrackSpec:
    return TrackSpec(kind="ballasted", fastener_spacing=a, pad_stiffness=kp, pad_damping=0.0,
                     ballast=BallastSpec(ballast_stiffness=kb, ballast_damping=0.0))  # fmt: skip


# --------------------------------------------------------------------------- closed forms


def discrete_support_deflection(P: float, k: float, a: float) -> float:
    """Exact deflection under a load P above one support of an infinite EB beam on supports
    of stiffness k every a.

    The beam's Fourier transform is W = (P - sum_n k w_n e^{-i xi n a}) / (EI xi^4); sampling at
    the supports, the DTFT of w_n is (P - k w~) S / (a EI) with S(xi) = sum_m (xi + 2 pi m/a)^-4
    = (a/2)^4 (csc^4 t - 2/3 csc^2 t), t = xi a / 2 (the partial-fraction sum of csc^2). So
    w~ = P S / (a EI + k S) and w_0 = (a / pi) int_0^{pi/a} w~ d xi.
    """

    def inv_s(xi: float) -> float:
        t = xi * a / 2
        c2 = 1.0 / math.sin(t) ** 2
        return 1.0 / ((a / 2) ** 4 * (c2 * c2 - 2.0 / 3.0 * c2))

    val, _ = integrate.quad(lambda xi: P / (a * EI * inv_s(xi) + k), 1e-12, math.pi / a,
                            epsabs=0, epsrel=1e-12, limit=200)  # fmt: skip
    return a / math.pi * val


def two_layer_deflection(P: float, k1: float, EI2: float, k2: float) -> float:
    """Static deflection under P of a rail (EI) on a continuous layer k1 over a beam EI2 on a
    layer k2 (N/m per m): W1 = P (EI2 xi^4 + k1 + k2) / det, w1(0) = (1/pi) int_0^inf W1."""

    def w1(xi: float) -> float:
        a11, a22 = EI * xi**4 + k1, EI2 * xi**4 + k1 + k2
        return P * a22 / (a11 * a22 - k1 * k1)

    val, _ = integrate.quad(w1, 0.0, np.inf, epsabs=0, epsrel=1e-11, limit=400)
    return val / math.pi


def pad_resonance_hz(k: float, a: float) -> float:
    """Bloch phase 0 of an EB beam on springs k every a: the lowest root of the cell's
    determinant (symmetric half cell [0, a/2]: w'(0) = 0, 2 EI w'''(0+) = -k w(0),
    w'(a/2) = w'''(a/2) = 0)."""

    def det(omega: float) -> float:
        lam = (MASS * omega**2 / EI) ** 0.25
        s = lam * a / 2
        m = np.array([
            [-k, -k, 4 * EI * lam**3],
            [-math.sin(s), math.sinh(s), math.cos(s) - math.cosh(s)],
            [math.sin(s), math.sinh(s), -(math.cos(s) + math.cosh(s))],
        ])  # fmt: skip
        return float(np.linalg.det(m))

    w0 = math.sqrt(k / (MASS * a))  # the smeared (Winkler) estimate brackets the root
    return optimize.brentq(det, 0.5 * w0, 1.2 * w0, xtol=1e-12) / (2 * math.pi)


# --------------------------------------------------------------------------- tests


@pytest.mark.parametrize("kp", [6.0e7, 2.0e8])
def test_static_load_above_a_support_matches_the_exact_discrete_support_solution(kp):
    # pads in series with stiff ballast under rigid ground: support stiffness 1/(1/kp + 1/kb)
    a, kb, P = 0.6, 1.0e10, -1.0e5
    s = on_rigid_bed(sleepers(kp, kb, a), 60 * a)
    xf = s.track.fasteners_x[0]
    x = np.array([xf[30]])
    N = s.rail_matrix(x, np.array([0]))
    u = spla.spsolve(s.K.tocsc(), N.T @ np.array([P]))
    exact = discrete_support_deflection(P, 1.0 / (1.0 / kp + 1.0 / kb), a)
    # cubic elements are exact for static point loads: only the 18 m to the rail ends differ
    assert float((N @ u)[0]) == pytest.approx(exact, rel=1e-6)


def test_static_two_layer_foundation_converges_to_the_continuous_solution():
    # rail on pads every a over one continuous slab beam on mortar (lumped per slab node):
    # the discrete layers tend to the continuous two-layer foundation as a^2
    slab = SlabSpec(length=1000.0, gap=0.0)
    k1_per_m, P = 1.0e8, -1.0e5
    exact = two_layer_deflection(P, k1_per_m, slab.half_EI, slab.mortar_per_length)
    errors = []
    for a in (0.2, 0.1):
        spec = TrackSpec(kind="slab", fastener_spacing=a, pad_stiffness=k1_per_m * a,
                         pad_damping=0.0, slab=slab)  # fmt: skip
        s = on_rigid_bed(spec, 400 * a)
        x = np.array([s.track.fasteners_x[0][200]])
        N = s.rail_matrix(x, np.array([0]))
        u = spla.spsolve(s.K.tocsc(), N.T @ np.array([P]))
        errors.append(abs(float((N @ u)[0]) / exact - 1.0))
    assert errors[0] < 5e-3
    assert errors[1] < errors[0] / 3.0  # second order in the spacing


def _bloch_cell(kp: float, a: float, n_el: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """One periodic cell of the track's rail (beam_matrices, n_el elements from mid-bay to
    mid-bay, the pad to rigid ground at the centre): K, M on (w, w') of n_el + 1 nodes."""
    x = np.linspace(-a / 2, a / 2, n_el + 1)
    Ke, Me = beam_matrices(EI, MASS, np.diff(x))
    n = 2 * (n_el + 1)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(n_el):
        d = slice(2 * e, 2 * e + 4)
        K[d, d] += Ke[e]
        M[d, d] += Me[e]
    K[n_el, n_el] += kp  # the centre node's w (n_el even)
    return K, M


@pytest.mark.parametrize("kp", [6.0e7, 1.2e8])
def test_rail_on_pads_pad_resonance_and_pinned_pinned_frequency(kp):
    a = 0.625
    K, M = _bloch_cell(kp, a)
    n = K.shape[0]
    for phase, expected in (
        (0.0, pad_resonance_hz(kp, a)),
        (math.pi, (math.pi / a) ** 2 * math.sqrt(EI / MASS) / (2 * math.pi)),
    ):
        # Bloch condition: last node = e^{i phase} first node
        T = np.zeros((n, n - 2), dtype=complex)
        T[: n - 2, :] = np.eye(n - 2)
        T[n - 2 :, :2] = np.exp(1j * phase) * np.eye(2)
        lam = scipy.linalg.eigh(T.conj().T @ K @ T, T.conj().T @ M @ T, eigvals_only=True)
        f = np.sqrt(lam) / (2 * math.pi)
        # 8 cubic elements per bay: the discretisation error is of order 1e-6 here
        assert np.min(np.abs(f / expected - 1.0)) < 1e-4, (phase, expected, f[:4])
    # the pinned-pinned mode does not compress the pads: the same for any pad stiffness, and
    # the pad resonance lies below it
    assert pad_resonance_hz(kp, a) < (math.pi / a) ** 2 * math.sqrt(EI / MASS) / (2 * math.pi)


@pytest.mark.parametrize("ratio", [0.4, 0.7])
def test_moving_load_steady_state_deflection_and_critical_speed(ratio):
    # rail on closely spaced pads (a = 0.1 m, near-continuous foundation k = kp / a) on rigid
    # ground, a constant load moving at v = ratio * v_cr from its static state
    a, k, P = 0.1, 2.0e7, -5.0e4
    v_cr = (4 * k * EI / MASS**2) ** 0.25
    v = ratio * v_cr
    length = 160.0
    dt = 2e-4 * 300.0 / v
    s = on_rigid_bed(sleepers(k * a, 1e11, a), length, dt=dt, alpha=-0.05)
    x0 = 30.0
    x = np.array([x0])
    rail = np.array([0])
    N = s.rail_matrix(x, rail)
    u0 = spla.spsolve(s.K.tocsc(), N.T @ np.array([P]))
    static = float((N @ u0)[0])
    s._u = u0.copy()
    s._load = N.T @ np.array([P])
    # the load's speed rises as a cosine ramp over 40 m (a sudden start rings for long)
    ramp = 40.0
    t_ramp = 2 * ramp / v
    got = []
    t, xt = 0.0, x0
    while xt < 125.0:
        t += dt
        if t < t_ramp:
            xt = x0 + v / 2 * (t - t_ramp / math.pi * math.sin(math.pi * t / t_ramp))
        else:
            xt = x0 + ramp + v * (t - t_ramp)
        s.step(np.array([xt]), rail, np.array([P]))
        if xt > 95.0:  # the start's transients have left the load
            got.append(s.rail_response(np.array([xt]), rail)[0][0])
    # continuous foundation: w(0) = P beta / (2 k), beta = (k / 4 EI)^(1/4) (Hetenyi 1946)
    assert static == pytest.approx(P * (k / (4 * EI)) ** 0.25 / (2 * k), rel=2e-3)
    expected = 1.0 / math.sqrt(1.0 - ratio**2)
    # dt resolves the passage (0.2 ms x 300 m/s / v); the cosine start leaves ~0.3 % ripple
    assert np.mean(got) / static == pytest.approx(expected, rel=1e-3)
    assert np.ptp(got) < 0.01 * abs(static) * expected  # a steady state, not a transient


@pytest.mark.parametrize("use_kernel", [True, False])
@pytest.mark.parametrize("kind", ["slab", "ballasted"])
def test_modal_schur_step_and_flexibility_equal_the_coupled_system(kind, use_kernel):
    # the modal bridge + track stepper (Schur complement on the modes) against HHT-alpha on
    # the assembled coupled matrices (SparseHHT), same loads: the same algebra, to round-off
    from bridge_solver.hht import HHTParameters, SparseHHT
    from bridge_solver.modal import compute_modes
    from bridge_solver.models.beams import simply_supported_beam
    from bridge_solver.tracked import tracked_modal_stepper

    model = simply_supported_beam(24.0, 5e10, 1.5e4, n_elements=24, observation_x=[12.0])
    track = build_track(model, TrackSpec(kind=kind))
    basis = compute_modes(model, cutoff_hz=200.0)
    s = tracked_modal_stepper(model, track, basis, 1e-3, -0.05, use_kernel=use_kernel)
    assert s._hht.uses_kernel == (use_kernel and HAVE_GCC)
    M, C, K, rail_matrix, _ = s.coupled_equations()
    ref = SparseHHT(HHTParameters(-0.05), 1e-3, M, C, K)
    n = M.shape[0]
    u, v, a, f0 = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    rail = np.array([0, 1, 0, 1])
    for k in range(40):
        x = np.array([3.0, 3.0, 5.5, 5.5]) + 0.075 * (k + 1)
        f = -5.5e4 * np.array([1.0, 1.0, 0.9, 0.9])
        s.step(x, rail, f)
        f1 = rail_matrix(x, rail).T @ f
        u, v, a = ref.step(u, v, a, f0, f1)
        f0 = f1
    got = s.dof_response()
    for mine, theirs in zip(got, (u, v, a), strict=True):
        assert np.max(np.abs(mine - theirs)) <= 1e-9 * np.max(np.abs(theirs))
    # moving contacts (the compiled path keeps the blocks of contacts that stay in their
    # elements), then one contact fewer
    for k, x in enumerate([np.array([4.0, 4.0, 10.2, 17.0]) + 0.2 * k for k in range(4)]
                          + [np.array([4.9, 4.9, 11.1])]):  # fmt: skip
        r = rail[: x.size]
        N = rail_matrix(x, r)
        G_ref = N @ ref.displacement_per_load(N.T.toarray())
        assert np.allclose(s.contact_flexibility(x, r), G_ref, rtol=1e-9, atol=0.0), k


@pytest.mark.parametrize("kind", ["slab", "ballasted"])
def test_track_on_the_solid_viaduct_carries_the_wheel_loads_into_the_deck(kind):
    # static equilibrium of the track alone (rail held only at its far ends, on rigid ground
    # beyond the embankment): the bed springs return the wheel loads; and the rail deflects
    # more than the deck below it by the pad (and mortar or ballast) compression
    from bridge_solver.loads import RailInterpolator
    from bridge_solver.models.rail import RailSpec
    from bridge_solver.models.viaduct_solid import solid_viaduct
    from bridge_solver.tracked import tracked_full_stepper

    bed = RailSpec(mass_per_length=60.8e-3, I=3.09e-8)  # the factory's bed line
    model = solid_viaduct(blocks=1, mesh_size=1.0, rails=bed)
    track = build_track(model, TrackSpec(kind=kind))
    s = tracked_full_stepper(model, track, 1e-3, -0.05, rayleigh_frequencies_hz=(3.0, 100.0))
    x, rail, f = np.array([10.0, 10.0]), np.array([0, 1]), np.array([-5.5e4, -5.5e4])
    u = spla.spsolve(s.K.tocsc(), s.rail_matrix(x, rail).T @ f)
    nb = s.n_bridge
    deck = RailInterpolator(model.rails, model.n_dof).matrix(track.bed_x, track.bed_rail)
    stretch = u[nb:][track.bed_dof] - deck @ u[:nb]
    assert float(np.sum(track.bed_k * stretch)) == pytest.approx(float(f.sum()), rel=1e-6)
    w_rail = s.rail_matrix(x, rail) @ u
    w_deck = RailInterpolator(model.rails, model.n_dof).matrix(x, rail) @ u[:nb]
    assert np.all(w_rail < w_deck) and np.all(w_deck < 0)


def test_rail_leaves_the_track_onto_rigid_ground_without_a_step():
    # over the last END_LENGTH the pads stiffen to END_STIFFENING times; a beam on an elastic
    # foundation deflects as k^(-3/4) under a point load (Hetenyi 1946: w = P beta / 2k), so at
    # the last fastening, beside the held end, the rail deflects at most END_STIFFENING^(-3/4)
    # (0.30 at 5) of its deflection in the plain track
    from bridge_solver.models.track import END_LENGTH, END_STIFFENING, end_stiffening

    assert end_stiffening(np.array([0.0, END_LENGTH, 50.0]), 0.0, 100.0).tolist() == [
        END_STIFFENING, 1.0, 1.0]  # fmt: skip
    a, P = 0.6, -5.5e4
    s = on_rigid_bed(sleepers(6e7, 1e10, a), 60 * a)
    xf = s.track.fasteners_x[0]
    deflection = []
    for x in (xf[30], xf[-1]):
        N = s.rail_matrix(np.array([x]), np.array([0]))
        deflection.append(float((N @ spla.spsolve(s.K.tocsc(), N.T @ np.array([P])))[0]))
    interior, end = deflection
    assert interior < end < 0.0
    assert end / interior < END_STIFFENING**-0.75


def _least_contact_force(v: float, dt: float = 2e-4) -> float:
    """Least contact force (N) of one wheel rolling at ``v`` off the slab track (rigid bed,
    rail held at x = L, rigid ground beyond) over its last 12 m and 2 m of the ground.

    The wheel: half the FMU's wheelset (m_wheelset = 1803.16 kg), loaded by its static wheel
    load P = 55.5 kN (train_fmu/build.py): the primary suspension (1.2e6 N/m) sets the sprung
    masses' motion at a few Hz, so at the 80-130 Hz that matter here their load is constant.
    The contact: the linearised Hertz spring at P, k_H = 1.5 P^(1/3) / G with G = 4.57e-8
    R^-0.149, R = 0.43 m (Zhai, Vehicle-Track Coupled Dynamics, 2020), bonded (a negative force
    is a lift-off). Newmark's average acceleration on track and wheel, monolithic: each step
    eliminates the contact force exactly (one scalar unknown), from a static start 15 m
    before the held end."""
    a, m, P = 0.625, 1803.16 / 2.0, 5.55e4
    k_h = 1.5 * P ** (1.0 / 3.0) / (4.57e-8 * 0.43**-0.149)
    L = 40 * a
    s = on_rigid_bed(TrackSpec(kind="slab"), L)
    K, M, C = (q.tocsc() for q in (s.K, s.M, s.C))
    S = spla.splu((K + (4 / dt**2) * M + (2 / dt) * C).tocsc())

    def rail_row(x: float) -> np.ndarray:
        if x >= L:  # the rigid ground beyond the held end
            return np.zeros(K.shape[0])
        return s.rail_matrix(np.array([x]), np.array([0])).toarray().ravel()

    x = L - 15.0
    u = spla.spsolve(K, -P * rail_row(x))
    vel, acc = np.zeros_like(u), np.zeros_like(u)
    z, zd, zdd = float(rail_row(x) @ u) - P / k_h, 0.0, 0.0
    h = dt**2 / (4 * m)
    least = np.inf
    while x < L + 2.0:
        x += v * dt
        N = rail_row(x)
        y0 = S.solve(M @ ((4 / dt**2) * u + (4 / dt) * vel + acc) + C @ ((2 / dt) * u + vel))
        yN = S.solve(N) if N.any() else np.zeros_like(u)
        z0 = (m * ((4 / dt**2) * z + (4 / dt) * zd + zdd) - P) * h
        Q = k_h * (N @ y0 - z0) / (1.0 + k_h * (N @ yN + h))
        un, zn = y0 - Q * yN, z0 + Q * h
        accn = (4 / dt**2) * (un - u) - (4 / dt) * vel - acc
        vel, u, acc = vel + 0.5 * dt * (acc + accn), un, accn
        zddn = (4 / dt**2) * (zn - z) - (4 / dt) * zd - zdd
        zd, z, zdd = zd + 0.5 * dt * (zdd + zddn), zn, zddn
        if x > L - 12.0:
            least = min(least, float(Q))
    return least


def test_a_wheel_leaves_the_track_onto_rigid_ground_without_lifting_off():
    # the wheel must keep contact (force > 0) over the graded end and onto the rigid ground at
    # every speed of the sweeps' range (160-320 km/h, every 10 km/h). With END_STIFFENING = 20
    # this fails from 240 to 300 km/h (least force -0.44 P at 250 km/h), as the coupled
    # reference run lost contact at x = 94 m; with 5 the least force is 0.40 P (190 km/h).
    # dt = 0.2 ms gives the least forces of dt = 0.1 ms within 0.02 P at every speed.
    for kmh in range(160, 330, 10):
        assert _least_contact_force(kmh / 3.6) > 0.0, f"{kmh} km/h"


@pytest.mark.skipif(not HAVE_GCC, reason="the lazy repeat of a step needs the compiled kernel")
def test_repeated_step_is_lazy_and_equals_the_coupled_system():
    # the master's iterations: save, step with F1, restore, step with F2 (same contacts). The
    # second step is lazy (the rail from the contact flexibility, the state corrected when
    # next read); both the rail under the wheels and the state must equal HHT-alpha on the
    # assembled coupled matrices (SparseHHT) with F2, to round-off, over several steps
    from bridge_solver.hht import HHTParameters, SparseHHT
    from bridge_solver.modal import compute_modes
    from bridge_solver.models.beams import simply_supported_beam
    from bridge_solver.tracked import tracked_modal_stepper

    model = simply_supported_beam(24.0, 5e10, 1.5e4, n_elements=24, observation_x=[12.0])
    track = build_track(model, TrackSpec(kind="slab"))
    basis = compute_modes(model, cutoff_hz=200.0)
    s = tracked_modal_stepper(model, track, basis, 1e-3, -0.05)
    M, C, K, rail_matrix, obs = s.coupled_equations()
    ref = SparseHHT(HHTParameters(-0.05), 1e-3, M, C, K)
    n = M.shape[0]
    u, v, a, f0 = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    rail = np.array([0, 1, 0, 1])
    lazy = 0
    for k in range(30):
        x = np.array([3.0, 3.0, 5.5, 5.5]) + 0.075 * (k + 1)
        f2 = -5.5e4 * np.array([1.0, 1.0, 0.9, 0.9]) * (1.0 + 0.1 * np.sin(0.3 * k))
        if k % 3:
            s.contact_flexibility(x, rail)  # as the master's Newton does; on every third step
        state = s.save_state()  # the lazy step computes G itself
        s.step(x, rail, 0.8 * f2)
        s.restore_state(state)
        s.step(x, rail, f2)
        lazy += s._pending is not None
        w = s.rail_response(x, rail)
        N = rail_matrix(x, rail)
        f1 = N.T @ f2
        u, v, a = ref.step(u, v, a, f0, f1)
        f0 = f1
        for mine, theirs in zip(w, (N @ u, N @ v, N @ a), strict=True):
            assert np.max(np.abs(mine - theirs)) <= 1e-9 * np.max(np.abs(theirs))
        if k % 5 == 0:  # reading the bridge makes the lazy state real
            assert np.allclose(s.observe()[0], obs @ u, rtol=1e-9, atol=0.0)
    assert lazy == 30
    for mine, theirs in zip(s.dof_response(), (u, v, a), strict=True):
        assert np.max(np.abs(mine - theirs)) <= 1e-9 * np.max(np.abs(theirs))
