"""A constant force crossing a simply supported beam: HHT steppers against Fryba's series.

Fryba, *Vibration of Solids and Structures under Moving Loads* (1972; 3rd ed. 1999), section 1.3,
undamped case: a force P moving at speed c over an Euler-Bernoulli beam (span L, EI, mass per
length mu) from rest. Modal expansion w = sum_j q_j(t) sin(j pi x/L), for 0 <= t <= L/c:

    mu L/2 q_j'' + EI (j pi/L)^4 L/2 q_j = P sin(j Omega t),   Omega = pi c/L,

solved from rest (q_j(0) = q_j'(0) = 0) with omega_j = j^2 omega_1, omega_1 = (pi/L)^2 sqrt(EI/mu),
and Fryba's speed parameter alpha = Omega/omega_1 = c/(2 f_1 L):

    w(x, t) = 2 P L^3/(pi^4 EI) sum_j sin(j pi x/L) [sin(j Omega t) - (alpha/j) sin(omega_j t)]
                                                  / (j^2 (j^2 - alpha^2))

(Fryba eq. 1.30, w positive downwards for P downwards). The series converges like 1/j^4; 400
terms leave a tail below 1e-10 of the static deflection.
"""

from __future__ import annotations

import numpy as np
import pytest

from bridge_solver.damping import rayleigh_coefficients, rayleigh_ratio
from bridge_solver.full import FullOrderStepper
from bridge_solver.modal import ModalStepper, compute_modes
from bridge_solver.model import BridgeModel
from bridge_solver.models.beams import simply_supported_beam
from tests import closed_forms

L, EI, MU = 25.0, 2.0e10, 1.5e4  # f1 = 2.90 Hz
P, SPEED = 1.0e5, 50.0  # N (downwards), m/s: alpha = 0.345
DT = 1e-3


def fryba_deflection(x: float, t: np.ndarray) -> np.ndarray:
    """Downward deflection at ``x`` (Fryba eq. 1.30, undamped), 0 <= t <= L/c, 400 terms."""
    return closed_forms.fryba_deflection(x, t, P, SPEED, L, EI, MU)


@pytest.fixture(scope="module")
def beam() -> BridgeModel:
    return simply_supported_beam(
        L, EI, MU, n_elements=40, damping_ratio=0.0, observation_x={"mid": L / 2, "q": L / 4}
    )


def _cross(stepper: FullOrderStepper | ModalStepper) -> tuple[np.ndarray, np.ndarray]:
    """Run the load across; midspan and quarter-span displacement and midspan acceleration."""
    n = round(L / SPEED / DT)
    rail = np.array([0])
    force = np.array([-P])
    out = np.empty((n, 3))
    for k in range(1, n + 1):
        stepper.step(np.array([SPEED * k * DT]), rail, force)
        u, _, a = stepper.observe()
        out[k - 1] = u[0], u[1], a[0]
    return np.arange(1, n + 1) * DT, out


@pytest.mark.parametrize("alpha", [0.0, -0.05])
@pytest.mark.parametrize("kind", ["full", "modal"])
def test_midspan_deflection_matches_fryba(beam: BridgeModel, kind: str, alpha: float) -> None:
    if kind == "full":
        stepper: FullOrderStepper | ModalStepper = FullOrderStepper(beam, DT, alpha)
    else:
        stepper = ModalStepper(beam, DT, alpha, max_modes=20)
    t, out = _cross(stepper)
    for col, x in ((0, L / 2), (1, L / 4)):
        exact = -fryba_deflection(x, t)  # +z up, the load pushes down
        err = np.abs(out[:, col] - exact).max()
        assert err < 0.01 * np.abs(exact).max(), f"x = {x}: error {err:.3e}"


def test_dynamic_amplification_is_that_of_the_series(beam: BridgeModel) -> None:
    # The peak midspan deflection over the crossing relative to P L^3/(48 EI) (static midspan
    # deflection, beam theory) is the series' value.
    t, out = _cross(FullOrderStepper(beam, DT, 0.0))
    static = P * L**3 / (48 * EI)
    daf_fe = -out[:, 0].min() / static
    daf_series = fryba_deflection(L / 2, t).max() / static
    assert daf_fe == pytest.approx(daf_series, rel=5e-3)


def test_modal_with_all_modes_is_the_full_order_model() -> None:
    # Rayleigh damping is diagonal in the undamped modes (Chopra section 11.4): the modal model
    # with every mode and the Rayleigh ratio of each mode is the full-order model, step by step
    # (same HHT scheme), up to round-off.
    beam = simply_supported_beam(
        L, EI, MU, n_elements=12, damping_ratio=0.03, observation_x={"mid": L / 2, "q": L / 4}
    )
    f_hz = (1.0, 60.0)
    a0, a1 = rayleigh_coefficients(0.03, *f_hz)
    basis = compute_modes(beam, max_modes=beam.n_dof)
    full = FullOrderStepper(beam, DT, -0.05, rayleigh_frequencies_hz=f_hz)
    zeta = rayleigh_ratio(basis.omega, a0, a1)
    modal = ModalStepper(beam, DT, -0.05, basis=basis, damping_ratio=zeta)
    _, out_full = _cross(full)
    _, out_modal = _cross(modal)
    for col in (0, 2):
        scale = np.abs(out_full[:, col]).max()
        np.testing.assert_allclose(out_modal[:, col], out_full[:, col], rtol=0, atol=1e-9 * scale)
