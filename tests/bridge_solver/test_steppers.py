"""The two BridgeStepper implementations: snapshots, contact flexibility, static start, damping.

Closed forms: static midspan deflection of a simply supported Euler-Bernoulli beam under a
midspan force P is P L^3/(48 EI) (any beam-theory text, e.g. Timoshenko & Gere, *Mechanics of
Materials*, table G-2), and the Hermite beam element is nodally exact for point loads at nodes;
the logarithmic decrement of a mode with ratio zeta is 2 pi zeta/sqrt(1 - zeta^2) (Chopra,
*Dynamics of Structures*, eq. 2.2.8); Rayleigh damping fitted at f1 and f3 gives mode 1 exactly
that ratio (Chopra eq. 11.4.3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge_solver.errors import IntegratorError, LoadError
from bridge_solver.full import FullOrderStepper
from bridge_solver.modal import ModalStepper, compute_modes
from bridge_solver.model import BridgeModel
from bridge_solver.models.beams import simply_supported_beam

L, EI, MU = 25.0, 2.0e10, 1.5e4
F1 = math.pi / (2 * L**2) * math.sqrt(EI / MU)  # first bending frequency, Hz
DT = 1e-3


@pytest.fixture(scope="module")
def beam() -> BridgeModel:
    return simply_supported_beam(
        L, EI, MU, n_elements=40, damping_ratio=0.03, observation_x={"mid": L / 2}
    )


def _make(kind: str, model: BridgeModel, alpha: float = -0.05) -> FullOrderStepper | ModalStepper:
    if kind == "full":
        return FullOrderStepper(model, DT, alpha, rayleigh_frequencies_hz=(F1, 9 * F1))
    return ModalStepper(model, DT, alpha, max_modes=16)


def _loads(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Four moving contacts on both rails, one of them still before the bridge (ignored)."""
    x = np.array([-3.0, 2.0, 4.5, 11.0]) + 40.0 * k * DT
    rail = np.array([0, 1, 0, 1])
    force = -1e5 * (1.0 + 0.1 * np.sin(np.array([1.0, 2.0, 3.0, 4.0]) * k * DT * 30))
    return x, rail, force


KINDS = ["full", "modal"]


@pytest.mark.parametrize("kind", KINDS)
def test_save_restore_repeats_steps_bit_for_bit(beam: BridgeModel, kind: str) -> None:
    s = _make(kind, beam)
    for k in range(1, 30):
        s.step(*_loads(k))
    snap = s.save_state()

    def run() -> list[np.ndarray]:
        out = []
        for k in range(30, 40):
            x, rail, f = _loads(k)
            s.step(x, rail, f)
            out += [*s.rail_response(x, rail), *s.observe(), np.array([s.time])]
        return out

    first = run()
    s.step(*_loads(99))  # wander off before restoring
    s.restore_state(snap)
    second = run()
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kind", KINDS)
def test_contact_flexibility_is_the_step_derivative(beam: BridgeModel, kind: str) -> None:
    # The bridge is linear: repeating the step with force j perturbed by df changes the rail
    # displacements at t_{n+1} by exactly G[:, j] df (finite difference, round-off only).
    s = _make(kind, beam)
    for k in range(1, 20):
        s.step(*_loads(k))
    x, rail, f = _loads(20)
    G = s.contact_flexibility(x, rail)
    snap = s.save_state()
    s.step(x, rail, f)
    w0 = s.rail_response(x, rail)[0]
    df = 1e3
    fd = np.empty_like(G)
    for j in range(x.size):
        s.restore_state(snap)
        fj = f.copy()
        fj[j] += df
        s.step(x, rail, fj)
        fd[:, j] = (s.rail_response(x, rail)[0] - w0) / df
    np.testing.assert_allclose(G, fd, rtol=0, atol=1e-6 * np.abs(G).max())
    np.testing.assert_allclose(G, G.T, rtol=1e-12, atol=0)
    assert not G[0].any() and not G[:, 0].any()  # the contact before the bridge
    assert np.all(np.diag(G)[1:] > 0)


def test_static_start_is_the_beam_theory_deflection_and_stays_at_rest(beam: BridgeModel) -> None:
    P = 2e5
    x, rail, f = np.array([L / 2]), np.array([1]), np.array([-P])
    s = FullOrderStepper(beam, DT, -0.05, rayleigh_frequencies_hz=(F1, 9 * F1))
    s.start_static(x, rail, f)
    expected = -P * L**3 / (48 * EI)
    assert s.observe()[0][0] == pytest.approx(expected, rel=1e-10)
    for _ in range(50):
        s.step(x, rail, f)  # the same standing load: equilibrium, nothing moves
    u, v, a = s.observe()
    assert u[0] == pytest.approx(expected, rel=1e-10)
    assert abs(v[0]) < 1e-12 * abs(expected) / DT and abs(a[0]) < 1e-12 * abs(expected) / DT**2


def test_modal_static_start_converges_to_the_full_static_deflection(beam: BridgeModel) -> None:
    # Mode j of a simply supported beam carries a share 1/j^4 of the midspan static deflection
    # (series of P L^3/(48 EI), Fryba 1999 section 1.3): dropping the odd modes above 15 leaves
    # sum_{j odd >= 17} 1/j^4 / sum_{j odd} 1/j^4 = 1.1e-5 of it.
    P = 2e5
    x, rail, f = np.array([L / 2]), np.array([0]), np.array([-P])
    s = ModalStepper(beam, DT, 0.0, max_modes=16)
    s.start_static(x, rail, f)
    j = np.arange(1, 2001, 2)
    tail = (1 / j[j >= 17] ** 4).sum() / (1 / j**4).sum()
    assert s.observe()[0][0] == pytest.approx(-P * L**3 / (48 * EI), rel=2 * tail)
    assert s.observe()[0][0] != pytest.approx(-P * L**3 / (48 * EI), rel=tail / 10)


def test_full_order_free_decay_has_the_rayleigh_ratio_of_mode_1(beam: BridgeModel) -> None:
    # Loads sin(pi x_i/L) at the 39 interior nodes excite mode 1 only (discrete orthogonality of
    # the sines at equally spaced points); Rayleigh 3 % at f1 and f3 = 9 f1 gives mode 1
    # exactly 3 %. dt = T1/1000 and alpha = 0 (no numerical damping).
    xi = np.arange(1, 40) * L / 40
    s = FullOrderStepper(beam, 1e-3 / F1, 0.0, rayleigh_frequencies_hz=(F1, 9 * F1))
    s.start_static(xi, np.zeros(39, int), -1e4 * np.sin(np.pi * xi / L))
    none = np.zeros(0)
    n = round(8.0 / F1 / s.dt)
    u = np.empty(n)
    for k in range(n):
        s.step(none, none.astype(int), none)
        u[k] = s.observe()[0][0]
    i = np.flatnonzero((u[1:-1] > u[:-2]) & (u[1:-1] >= u[2:]) & (u[1:-1] > 0)) + 1
    a, b, c = u[i - 1], u[i], u[i + 1]
    peaks = b - 0.25 * (a - c) ** 2 / (a - 2 * b + c)
    delta = math.log(peaks[0] / peaks[-1]) / (peaks.size - 1)
    assert peaks.size >= 7
    assert delta / math.sqrt(4 * math.pi**2 + delta**2) == pytest.approx(0.03, abs=1e-3)


@pytest.mark.parametrize("kind", KINDS)
def test_loads_off_the_rail_do_nothing(beam: BridgeModel, kind: str) -> None:
    s = _make(kind, beam)
    for _ in range(10):
        s.step(np.array([-1.0, L + 0.5]), np.array([0, 1]), np.array([-1e5, -1e5]))
    assert not np.any(s.observe()[0])


def test_bad_construction_and_contacts(beam: BridgeModel) -> None:
    with pytest.raises(IntegratorError, match=r"damping ratio 0.03 needs rayleigh_frequencies_hz"):
        FullOrderStepper(beam, DT, 0.0)
    with pytest.raises(IntegratorError, match=r"HHT alpha = 0.2"):
        ModalStepper(beam, DT, 0.2, max_modes=4)
    msg = rf"max_modes = 1000, must be an integer in \[1, {beam.n_dof}\]"
    with pytest.raises(IntegratorError, match=msg):
        compute_modes(beam, max_modes=1000)
    other = simply_supported_beam(L, EI, MU, n_elements=10)
    with pytest.raises(IntegratorError, match=r"basis has \d+ DOFs"):
        ModalStepper(beam, DT, 0.0, basis=compute_modes(other, max_modes=3))
    s = ModalStepper(beam, DT, 0.0, max_modes=4)
    with pytest.raises(LoadError, match=r"force \(1,\) must have the shape of x \(2,\)"):
        s.step(np.zeros(2), np.zeros(2, int), np.zeros(1))


def test_cutoff_keeps_the_modes_below_it(beam: BridgeModel) -> None:
    # f_j = j^2 f1 for the simply supported beam: 60 Hz keeps j = 1..4 (f4 = 46 Hz, f5 = 73 Hz).
    basis = compute_modes(beam, cutoff_hz=60.0)
    assert basis.omega.size == 4
    np.testing.assert_allclose(basis.frequencies_hz, F1 * np.arange(1, 5) ** 2, rtol=1e-4)
