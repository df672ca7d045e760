"""Energy conservation of the undamped car under HHT-alpha with alpha = 0 (trapezoidal rule).

For M a + K u = f with f constant the trapezoidal rule conserves
E = v'Mv/2 + u'Ku/2 - u'f exactly (u'f is the potential of the constant load, e.g. gravity
about the equilibrium): E(n+1) - E(n) = du'(M (a_n + a_n+1)/2 + K (u_n + u_n+1)/2 - f) = 0.
The wheels are in the air, so the perturbation is chosen orthogonal to the free car's
zero-stiffness modes (rigid car, each bogie pitching with its wheelsets) to stay bounded.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.linalg

from cosim.fmu import VehicleSlave
from train_fmu.matrices import car_matrices


def test_undamped_trapezoidal_conserves_energy(train_fmu: Callable[[int], Path]) -> None:
    fmu = train_fmu(1)
    params = {"alpha": 0.0, "c_primary": 0.0, "c_secondary": 0.0}
    m = car_matrices(fmu, params)
    assert np.all(m.C == 0.0)
    null = scipy.linalg.null_space(m.K, rcond=1e-10)
    assert null.shape[1] == 5  # rigid bounce, pitch, roll + two bogie-with-wheelsets pitch modes
    d_force = 1e4 * scipy.linalg.null_space(null.T @ m.B)[:, 0]  # N, |d_force| = 10 kN
    f = m.B @ d_force
    n_steps, h = 10_000, 1e-3
    us, vs = np.empty((n_steps, 17)), np.empty((n_steps, 17))
    with VehicleSlave(fmu, params) as train:
        get_state = train.dll.cosim_train_get_state
        u, v, a = (np.zeros(17) for _ in range(3))
        ptr = [np.ctypeslib.as_ctypes(x) for x in (u, v, a)]
        forces = train.static_loads() + d_force
        for n in range(n_steps):
            train.step(h, forces)
            get_state(ctypes.c_void_p(train.component), *ptr)
            us[n], vs[n] = u, v
    strain = 0.5 * np.einsum("ni,ij,nj->n", us, m.K, us)
    energy = 0.5 * np.einsum("ni,ij,nj->n", vs, m.M, vs) + strain - us @ f
    # from step 1 on the load is constant (step 1 ramps it from the static load)
    scale = strain.max()
    assert scale > 1.0  # the perturbation does work (J)
    assert np.max(np.abs(energy - energy[0])) < 1e-8 * scale
