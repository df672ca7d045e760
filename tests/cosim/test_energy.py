"""Energy balance of the coupled run: undamped, alpha = 0, smooth rail, linear contact.

With the trapezoidal rule (HHT alpha = 0) each linear undamped side satisfies exactly
``E_{n+1} - E_n = 1/2 (u_{n+1} - u_n) . (f_n + f_{n+1})`` with ``E = 1/2 v'Mv + 1/2 u'Ku``
(multiply the update by the mean velocity: the stiffness terms cancel). Summing train, bridge
and the contact springs (``F = k delta``: ``1/2 k (d_{n+1}^2 - d_n^2) = 1/2 (F_n + F_{n+1})
(d_{n+1} - d_n)``) leaves two works, so that per step

    dE_train + dE_bridge + dE_contact = W_gravity + W_moving,
    W_gravity = -P0 . dz_wheel                      (the train's weight, relative coordinates)
    W_moving  = 1/2 F_n . (N_{n+1} - N_n) u_{n+1} + 1/2 F_{n+1} . (N_{n+1} - N_n) u_n,

where ``N_n`` interpolates the rail at the wheel positions of step n: the work of the
prescribed horizontal motion, zero for wheels that do not move along a deflected rail. The
test checks this balance over a whole crossing of the quick scenario to 1e-6 of the energy
exchanged: it holds only if both sides integrate what the contract says with the very same
interface forces.
"""

from __future__ import annotations

import ctypes
import tomllib
from pathlib import Path

import h5py
import numpy as np

from cosim.bridge_factory import build_bridge, build_stepper
from cosim.runner import run_scenario
from cosim.scenario import parse_scenario
from train_fmu.build import build_fmu
from train_fmu.matrices import train_matrices

ROOT = Path(__file__).resolve().parents[2]


class StateRecorder:
    """Observer keeping everything the energy balance needs, step by step."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []
        self._ptr = None

    def record(self, step, time, x, result, bridge, vehicle) -> None:
        slave = vehicle.slave
        if self._ptr is None:
            n = slave.n_cars * 17
            self._u, self._v, self._a = (np.zeros(n) for _ in range(3))
            self._ptr = [np.ctypeslib.as_ctypes(a) for a in (self._u, self._v, self._a)]
            self._get = slave.dll.cosim_train_get_state
        self._get(ctypes.c_void_p(slave.component), *self._ptr)
        q, qd = bridge._state[0].copy(), bridge._state[1].copy()
        psi = bridge._psi(x, vehicle.wheels.rails).copy()
        self.rows.append(
            (x.copy(), result.forces.copy(), result.z_wheel.copy(), self._u.copy(),
             self._v.copy(), q, qd, psi)
        )  # fmt: skip


def test_work_of_gravity_and_motion_equals_the_change_in_energy(tmp_path: Path) -> None:
    data = tomllib.loads((ROOT / "scenarios" / "quick.toml").read_text())
    undamped = {"c_primary": 0.0, "c_secondary": 0.0}
    data["bridge"]["damping_ratio"] = 0.0
    data["integrator"]["alpha"] = 0.0
    data["vehicle"]["parameters"] = undamped
    data["contact"] = {"law": "linear", "stiffness": 1.1e9}
    data["coupling"] = {"tolerance": {"force_abs": 1e-9, "force_rel": 1e-14}}
    scenario = parse_scenario(data, "energy", base_dir=ROOT / "scenarios")
    states = StateRecorder()
    out = run_scenario(scenario, tmp_path / "run", report=False, extra_observers=[states])
    assert out.error is None, out.error

    k = 1.1e9
    m = train_matrices(build_fmu(scenario.vehicle.cars), undamped)
    assert np.all(m.C == 0.0)
    stepper = build_stepper(scenario, build_bridge(scenario), scenario.integrator)
    w2 = stepper.basis.omega**2
    rails = np.array([0, 1] * (4 * scenario.vehicle.cars))
    with h5py.File(out.results) as f:
        static = f["wheels/static_load"][()]
        assert np.array_equal(f["wheels/rail"][()], rails)
    assert all(np.all(row[1] > 0) for row in states.rows)  # no wheel lifts: F = k delta

    # initial state: at rest in the static equilibrium, every contact carrying P0
    x1 = states.rows[0][0]
    prev = {
        "F": static,
        "z": np.zeros_like(static),
        "q": np.zeros_like(w2),
        "psi": stepper._psi(x1 - scenario.motion.speed * scenario.integrator.dt, rails),
    }
    E0 = 0.5 * np.sum(static**2) / k
    change, work = [], []
    for _x, F, z, u, v, q, qd, psi in states.rows:
        energy = (
            0.5 * v @ m.M @ v + 0.5 * u @ m.K @ u  # train
            + 0.5 * (qd @ qd + w2 @ q**2)  # bridge, mass-normalised modes
            + 0.5 * np.sum(F**2) / k  # contact springs
        )  # fmt: skip
        dN = psi - prev["psi"]
        w_gravity = -static @ (z - prev["z"])
        w_moving = 0.5 * prev["F"] @ (dN @ q) + 0.5 * F @ (dN @ prev["q"])
        change.append(energy - E0)
        work.append(w_gravity + w_moving)
        prev = {"F": F, "z": z, "q": q, "psi": psi}
    work = np.cumsum(work)
    scale = np.max(np.abs(work))
    assert scale > 1.0  # joules exchanged: the train does sink into the span
    np.testing.assert_allclose(np.array(change), work, rtol=0, atol=1e-6 * scale)
