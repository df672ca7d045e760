"""Modal model against the full-order model under a moving load: modes kept vs error.

A 24 m simply supported beam (EI 5e10 N m^2, 1.5e4 kg/m, 48 elements, f1 = 5.0 Hz), 3 %
damping (Rayleigh at f1 and 100 Hz for the full-order model; the modal model gets the same
Rayleigh ratio in each mode, so the only difference is truncation), a 100 kN force at 75 m/s,
dt = 1 ms, alpha = -0.05, observed at midspan and at x = 1 m (near a support) over the crossing
and 0.3 s of free vibration. Prints the maximum error relative to the full-order peak.
"""

from __future__ import annotations

import numpy as np

from bridge_solver.damping import rayleigh_coefficients, rayleigh_ratio
from bridge_solver.full import FullOrderStepper
from bridge_solver.modal import ModalStepper, compute_modes
from bridge_solver.models.beams import simply_supported_beam

L, DT, SPEED = 24.0, 1e-3, 75.0


def run(stepper: FullOrderStepper | ModalStepper) -> np.ndarray:
    n = round((L / SPEED + 0.3) / DT)
    out = np.empty((n, 4))
    for k in range(1, n + 1):
        x = SPEED * k * DT
        if x <= L:
            stepper.step(np.array([x]), np.array([0]), np.array([-1e5]))
        else:
            stepper.step(np.zeros(0), np.zeros(0, int), np.zeros(0))
        u, _, a = stepper.observe()
        out[k - 1] = u[0], a[0], u[1], a[1]
    return out


def main() -> None:
    model = simply_supported_beam(
        L, 5e10, 1.5e4, n_elements=48, damping_ratio=0.03, observation_x={"mid": 12.0, "end": 1.0}
    )
    basis = compute_modes(model, max_modes=model.n_dof)
    f_hz = (basis.frequencies_hz[0], 100.0)
    a0, a1 = rayleigh_coefficients(0.03, *f_hz)
    ref = run(FullOrderStepper(model, DT, -0.05, rayleigh_frequencies_hz=f_hz))
    peak = np.abs(ref).max(axis=0)
    print("| modes | top mode (Hz) | mid u | mid a | x=1 m u | x=1 m a |")
    print("|---|---|---|---|---|---|")
    for m in (1, 3, 5, 10, 20, 40, model.n_dof):
        b = basis.truncated(m)
        zeta = rayleigh_ratio(b.omega, a0, a1)
        out = run(ModalStepper(model, DT, -0.05, basis=b, damping_ratio=zeta))
        err = np.abs(out - ref).max(axis=0) / peak
        cells = " | ".join(f"{e:.2e}" for e in err)
        print(f"| {m} | {b.frequencies_hz[-1]:.1f} | {cells} |")


if __name__ == "__main__":
    main()
