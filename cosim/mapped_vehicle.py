"""Third-party vehicle FMUs behind the loop's vehicle protocols, through a mapping file.

- :class:`MappedForceVehicle`: port kind a (contact forces in, wheel motion out), the same
  protocol as :class:`cosim.vehicle.FmuForceVehicle`.
- :class:`MappedDisplacementVehicle`: port kind b (rail motion in, contact forces out).

FMI 2.0 and FMI 3.0 Co-Simulation FMUs alike (:func:`cosim.fmu.mapped.open_slave`).
Step sensitivities for the interface Newton come from the FMU's directional derivatives when
the mapping says the FMU returns the contract's step-ahead derivatives, otherwise from finite
differences by rollback (one extra step per wheel, once per step size: the model is assumed
linear, which the implicit scheme's convergence check then confirms or refutes).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import read_model_description
from numpy.typing import NDArray

from cosim.coupling.sides import Wheels
from cosim.fmu.errors import FmuError
from cosim.fmu.mapped import MappedSlave, open_slave
from cosim.fmu.mapping import ResolvedMapping, load_mapping, resolve_mapping

__all__ = [
    "MappedDisplacementVehicle",
    "MappedForceVehicle",
    "open_mapped_vehicle",
]

log = logging.getLogger(__name__)

_CAR_ROLES = ("az", "az_front", "az_rear")


class _MappedVehicle:
    """Shared part: geometry, car outputs, the rollback slot, finite differences."""

    port = ""
    _inputs: tuple[str, ...] = ()
    _outputs: tuple[str, ...] = ()

    def __init__(self, slave: MappedSlave) -> None:
        self.slave = slave
        m = slave.mapping
        self.n_cars = m.n_cars
        self.can_rollback = slave.can_rollback
        self.wheels = Wheels(
            offsets=self._geometry("x"),
            rails=np.where(self._geometry("y") > 0.0, 0, 1).astype(np.int64),
            static_loads=self._static_loads(),
        )
        self._slot: Any = None  # the FMU's state slot (fmi2FMUstate / fmi3FMUState)
        self._values = slave.get_outputs()  # at the end of initialisation (t = 0)
        self._sensitivity: dict[tuple[float, float], NDArray] = {}
        self._check_geometry()

    def _geometry(self, role: str) -> NDArray[np.float64]:
        m = self.slave.mapping
        if role in m.numbers:
            return m.numbers[role].copy()
        return self.slave.read(role)

    def _static_loads(self) -> NDArray[np.float64]:
        m = self.slave.mapping
        if "static_load" in m.numbers or "static_load" in m.ports:
            return self._geometry("static_load")
        loads = self.slave.start_values("force")
        if loads is None:
            msg = (
                f"{m.source}: wheel.static_load: not given and {m.ports['force'].names[0]!r} "
                "has no start value"
            )
            raise FmuError(msg)
        return loads

    def _check_geometry(self) -> None:
        w, src = self.wheels, self.slave.mapping.source
        if not (np.all(np.isfinite(w.offsets)) and np.all(w.offsets >= 0.0)):
            msg = f"{src}: wheel.x = {w.offsets.tolist()}: offsets behind the front must be >= 0"
            raise FmuError(msg)
        if not (np.all(np.isfinite(w.static_loads)) and np.all(w.static_loads > 0.0)):
            msg = f"{src}: wheel.static_load = {w.static_loads.tolist()}: must be > 0 N"
            raise FmuError(msg)

    def _advance(self, time: float, dt: float, *inputs: NDArray) -> None:
        self.slave.time = time
        self.slave.set_inputs(*inputs)
        self.slave.do_step(dt)
        self._values = self.slave.get_outputs()

    def _role(self, role: str) -> NDArray[np.float64]:
        if role not in self.slave.mapping.ports:
            return np.full(self.wheels.n, np.nan)
        return self.slave.output(self._values, role).copy()

    def car_accelerations(self) -> NDArray:
        acc = np.full((self.n_cars, 3), np.nan)
        for j, role in enumerate(_CAR_ROLES):
            if role in self.slave.mapping.ports:
                acc[:, j] = self.slave.output(self._values, role)
        return acc

    def save_state(self) -> tuple[float, NDArray]:
        if self._slot is None:
            self._slot = self.slave.save_state()
        else:
            self.slave.save_state_into(self._slot)
        return self.slave.time, self._values.copy()

    def restore_state(self, state: tuple[float, NDArray]) -> None:
        assert self._slot is not None, "restore_state before save_state"
        self.slave.restore_state(self._slot)
        self.slave.time, self._values = state[0], state[1].copy()

    def _finite_difference(
        self, dt: float, base: tuple[NDArray, ...], perturb: tuple[NDArray, ...], out: str
    ) -> NDArray:
        """Columns ``(out(base + perturb_j) - out(base)) / 1`` by rollback, state unchanged.

        ``perturb[k]`` is the step of input k per unit of the column variable, applied to one
        wheel at a time.
        """
        if not self.can_rollback:
            msg = (
                f"{self.slave.path}: finite-difference sensitivities need rollback "
                f"({self.slave.capabilities.names[0]} is false)"
            )
            raise FmuError(msg)
        state = self.slave.save_state()
        saved = self.slave.time, self._values.copy()
        try:
            n = self.wheels.n
            self._advance(saved[0], dt, *base)
            ref = self._role(out)
            jac = np.empty((ref.size, n))
            for j in range(n):
                self.slave.restore_state(state)
                inputs = []
                for b, p in zip(base, perturb, strict=True):
                    x = b.copy()
                    x[j] += p[j]
                    inputs.append(x)
                self._advance(saved[0], dt, *inputs)
                jac[:, j] = self._role(out) - ref
            self.slave.restore_state(state)
        finally:
            self.slave.time, self._values = saved
            self.slave.free_state(state)
        return jac

    def close(self) -> None:
        if self._slot is not None:
            self.slave.free_state(self._slot)
            self._slot = None
        self.slave.close()


class MappedForceVehicle(_MappedVehicle):
    """Port kind a: forces at the end of the step in, wheel contact-point motion out."""

    port = "force-driven"
    _inputs = ("force",)
    _outputs = ("displacement", "velocity", *_CAR_ROLES)

    def step(self, time: float, dt: float, forces: NDArray) -> None:
        self._advance(time, dt, forces)

    def wheel_motion(self) -> tuple[NDArray, NDArray]:
        return self._role("displacement"), self._role("velocity")

    def compliance(self, dt: float) -> NDArray:
        """``S[i, j] = dz_i(t+dt) / dF_j(t+dt)`` (m/N), computed once per dt."""
        key = (dt, 0.0)
        if key not in self._sensitivity:
            m = self.slave.mapping
            if m.derivatives.step_ahead and self.slave.has_derivatives:
                if m.derivatives.step_parameter:
                    self.slave.set_parameters({m.derivatives.step_parameter: dt})
                s = self.slave.directional_derivative("displacement", "force")
            else:
                eps = 1e-4 * self.wheels.static_loads
                s = (
                    self._finite_difference(dt, (self.wheels.static_loads,), (eps,), "displacement")
                    / eps[None, :]
                )
            self._sensitivity[key] = s
        return self._sensitivity[key]


class MappedDisplacementVehicle(_MappedVehicle):
    """Port kind b: rail displacement and velocity at the end of the step in, forces out."""

    port = "displacement-driven"
    _inputs = ("rail_displacement", "rail_velocity")
    _outputs = ("contact_force", "wheel_displacement", "wheel_velocity", *_CAR_ROLES)

    def step(self, time: float, dt: float, z_rail: NDArray, vz_rail: NDArray) -> None:
        self._advance(time, dt, z_rail, vz_rail)

    def contact_forces(self) -> NDArray:
        return self._role("contact_force")

    def wheel_motion(self) -> tuple[NDArray, NDArray]:
        return self._role("wheel_displacement"), self._role("wheel_velocity")

    def force_sensitivity(self, dt: float, velocity_gain: float) -> NDArray:
        """``K[i, j] = dF_i / dz_rail_j`` with ``dvz_rail = velocity_gain dz_rail`` (N/m)."""
        key = (dt, velocity_gain)
        if key not in self._sensitivity:
            m = self.slave.mapping
            if m.derivatives.step_ahead and self.slave.has_derivatives:
                if m.derivatives.step_parameter:
                    self.slave.set_parameters({m.derivatives.step_parameter: dt})
                k = self.slave.directional_derivative("contact_force", "rail_displacement")
                k += velocity_gain * self.slave.directional_derivative(
                    "contact_force", "rail_velocity"
                )
            else:
                eps = 1e-6
                n = self.wheels.n
                zero = np.zeros(n)
                k = (
                    self._finite_difference(
                        dt,
                        (zero, zero),
                        (np.full(n, eps), np.full(n, velocity_gain * eps)),
                        "contact_force",
                    )
                    / eps
                )
            self._sensitivity[key] = k
        return self._sensitivity[key]


_ADAPTERS: dict[str, type[_MappedVehicle]] = {
    "force-driven": MappedForceVehicle,
    "displacement-driven": MappedDisplacementVehicle,
}


def resolve_for(fmu: Path, mapping_path: Path) -> ResolvedMapping:
    """Load ``mapping_path`` and resolve it against ``fmu``'s model description."""
    mapping = load_mapping(mapping_path)
    md = read_model_description(str(fmu))
    return resolve_mapping(mapping, md, str(mapping_path), fmu.name)


def open_mapped_vehicle(
    fmu: Path,
    mapping: ResolvedMapping,
    parameters: dict[str, Any],
    alpha: float | None = None,
    substeps: int | None = None,
) -> MappedForceVehicle | MappedDisplacementVehicle:
    """Instantiate, parameterise and initialise a mapped vehicle FMU.

    ``alpha`` / ``substeps`` go to the parameters the mapping's ``[integrator]`` names.
    """
    params: dict[str, Any] = {}
    if mapping.integrator.alpha and alpha is not None:
        params[mapping.integrator.alpha] = alpha
    if mapping.integrator.substeps and substeps is not None:
        params[mapping.integrator.substeps] = substeps
    params.update(parameters)
    cls = _ADAPTERS[mapping.port]
    slave = open_slave(fmu, mapping, cls._inputs, cls._outputs, params)
    try:
        return cls(slave)
    except BaseException:
        slave.close()
        raise
