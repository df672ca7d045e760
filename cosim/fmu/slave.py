"""Hot-loop wrapper of a force-driven vehicle FMU (docs/vehicle-fmu-contract.md, port kind a).

Thin by design: fmpy loads the binary (``fmpy.fmi2.FMU2Slave``), this class resolves the
contract's value references by name once, keeps preallocated ctypes buffers for the wheel
forces and outputs, and sends every FMI call through one chokepoint (``_check``) that raises
:class:`~cosim.fmu.errors.FmuCallError` with the function, the status, the instance and the
messages the FMU logged. The FMU's logger feeds ``logging`` and that per-instance message list.
"""

from __future__ import annotations

import ctypes
import logging
import re
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2FMUstate,
)
from numpy.typing import NDArray

from cosim.fmu.errors import FmuCallError, FmuError
from cosim.fmu.fmi2_base import Fmi2Base

__all__ = ["VehicleSlave"]

log = logging.getLogger(__name__)

_WHEEL = re.compile(r"^wheel\[(\d+)\]\.(F|z|vz|x|y|F_static)$")
_CAR = re.compile(r"^car\[(\d+)\]\.(az|az_front|az_rear)$")


def _indexed(names: dict[str, Any], kind: str, n: int, where: str) -> list[Any]:
    """``[names[f"wheel[1].{kind}"], ...]`` for 1..n, with every missing name in one error."""
    wanted = [f"{where}[{i}].{kind}" for i in range(1, n + 1)]
    missing = [name for name in wanted if name not in names]
    if missing:
        shown = ", ".join(missing[:5]) + (" ..." if len(missing) > 5 else "")
        msg = f"FMU lacks {len(missing)} contract variable(s): {shown}"
        raise FmuError(msg)
    return [names[name] for name in wanted]


class VehicleSlave(Fmi2Base):
    """One instance of a force-driven vehicle FMU, initialised and ready to step.

    Args:
        fmu_path: the ``.fmu`` file.
        parameters: start values by variable name (Real or Integer parameters), set before
            initialisation, e.g. ``{"alpha": -0.1, "substeps": 2}``.
        instance_name: name used in FMU log messages and errors.
        start_time: time of the first communication point, s.

    Raises:
        FmuError: the FMU is not Co-Simulation or lacks a contract variable or parameter.
        FmuCallError: an FMI call failed (the FMU's message is included).
    """

    def __init__(
        self,
        fmu_path: Path | str,
        parameters: Mapping[str, float] | None = None,
        *,
        instance_name: str = "vehicle",
        start_time: float = 0.0,
    ) -> None:
        self.path = Path(fmu_path)
        self.instance = instance_name
        self.messages: deque[str] = deque(maxlen=20)
        self.md = read_model_description(str(self.path))
        if self.md.coSimulation is None:
            msg = f"{self.path}: not a Co-Simulation FMU"
            raise FmuError(msg)
        self.can_rollback = bool(self.md.coSimulation.canGetAndSetFMUstate)
        self.has_derivatives = bool(self.md.coSimulation.providesDirectionalDerivative)
        by_name = {v.name: v for v in self.md.modelVariables}
        self._vars = by_name
        wheels = sorted({int(m.group(1)) for n in by_name if (m := _WHEEL.match(n))})
        cars = sorted({int(m.group(1)) for n in by_name if (m := _CAR.match(n))})
        self.n_wheels = len(wheels)
        self.n_cars = len(cars)
        if self.n_wheels == 0:
            msg = f"{self.path}: no wheel[i].F / wheel[i].z variables (contract port kind a)"
            raise FmuError(msg)
        vr = {n: v.valueReference for n, v in by_name.items()}
        nw = self.n_wheels
        self._vr_f = (ctypes.c_uint * nw)(*_indexed(vr, "F", nw, "wheel"))
        self._vr_out = (ctypes.c_uint * (2 * nw))(
            *_indexed(vr, "z", nw, "wheel"), *_indexed(vr, "vz", nw, "wheel")
        )
        self._vr_geom = (ctypes.c_uint * (2 * nw))(
            *_indexed(vr, "x", nw, "wheel"), *_indexed(vr, "y", nw, "wheel")
        )
        self._vr_car = (ctypes.c_uint * (3 * self.n_cars))(
            *(vr[f"car[{k}].{key}"] for k in cars for key in ("az", "az_front", "az_rear"))
        )
        self._f = (ctypes.c_double * nw)()
        self._out = (ctypes.c_double * (2 * nw))()
        self._car = (ctypes.c_double * (3 * self.n_cars))()
        self._f_np = np.ctypeslib.as_array(self._f)
        self._out_np = np.ctypeslib.as_array(self._out)
        self._car_np = np.ctypeslib.as_array(self._car)
        self._seed = (ctypes.c_double * nw)()
        self._dd = (ctypes.c_double * (2 * nw))()
        self._unzip = extract(str(self.path))
        self._callbacks = self._make_callbacks()
        self._fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self._unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._c: Any = None
        try:
            self._fmu.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            self._cleanup_dir()
            raise FmuCallError("fmi2Instantiate", 3, instance_name, list(self.messages)) from exc
        self._c = self._fmu.component
        dll = self._fmu.dll
        self._set_real = dll.fmi2SetReal
        self._get_real = dll.fmi2GetReal
        self._do_step = dll.fmi2DoStep
        self._set_real.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(ctypes.c_uint),
            ctypes.c_size_t,
            ctypes.POINTER(ctypes.c_double),
        ]
        self._get_real.argtypes = self._set_real.argtypes
        self._do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        for f in (self._set_real, self._get_real, self._do_step):
            f.restype = ctypes.c_int
        # snapshot calls of every implicit step (argument types as fmpy declares them)
        self._get_state = dll.fmi2GetFMUstate
        self._set_state = dll.fmi2SetFMUstate
        self.time = start_time
        self._initialise(start_time, parameters or {})

    # ------------------------------------------------------------------ values

    def get_real(self, names: list[str]) -> NDArray[np.float64]:
        """Values of Real variables by name (slow path: for parameters and checks)."""
        vrs = (ctypes.c_uint * len(names))(*(self._vars[n].valueReference for n in names))
        out = (ctypes.c_double * len(names))()
        self.messages.clear()
        self._check(self._get_real(self._c, vrs, len(names), out), "fmi2GetReal")
        return np.array(out[:], dtype=np.float64)

    def wheel_geometry(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Longitudinal offsets behind the train front (m, >= 0) and lateral positions (m)."""
        vals = (ctypes.c_double * (2 * self.n_wheels))()
        self._check(self._get_real(self._c, self._vr_geom, 2 * self.n_wheels, vals), "fmi2GetReal")
        arr = np.ctypeslib.as_array(vals).copy()
        return arr[: self.n_wheels], arr[self.n_wheels :]

    def static_loads(self) -> NDArray[np.float64]:
        """Wheel loads at rest (N): ``wheel[i].F_static`` if offered, else the F start values."""
        if all(f"wheel[{i}].F_static" in self._vars for i in range(1, self.n_wheels + 1)):
            return self.get_real([f"wheel[{i}].F_static" for i in range(1, self.n_wheels + 1)])
        return np.array(
            [float(self._vars[f"wheel[{i}].F"].start) for i in range(1, self.n_wheels + 1)]
        )

    # ------------------------------------------------------------------ hot loop

    def set_forces(self, forces: NDArray[np.float64]) -> None:
        """Wheel contact forces (N, compression positive) at the END of the next step."""
        self._f_np[:] = forces
        status = self._set_real(self._c, self._vr_f, self.n_wheels, self._f)
        if status > 1:
            self._check(status, "fmi2SetReal")

    def do_step(self, dt: float) -> None:
        """Advance from ``self.time`` to ``self.time + dt``."""
        status = self._do_step(self._c, self.time, dt, 1)
        if status > 1:
            self._check(status, "fmi2DoStep")
        self.time += dt

    def step(self, dt: float, forces: NDArray[np.float64]) -> None:
        """``set_forces(forces)`` then ``do_step(dt)``."""
        self.set_forces(forces)
        self.do_step(dt)

    def get_outputs(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Wheel contact-point vertical displacement (m) and velocity (m/s), views of the buffer
        (overwritten by the next call: copy to keep)."""
        status = self._get_real(self._c, self._vr_out, 2 * self.n_wheels, self._out)
        if status > 1:
            self._check(status, "fmi2GetReal")
        return self._out_np[: self.n_wheels], self._out_np[self.n_wheels :]

    def car_accelerations(self) -> NDArray[np.float64]:
        """Car-body vertical accelerations, shape (n_cars, 3): centre, front bogie, rear bogie."""
        status = self._get_real(self._c, self._vr_car, 3 * self.n_cars, self._car)
        if status > 1:
            self._check(status, "fmi2GetReal")
        return self._car_np.reshape(self.n_cars, 3).copy()

    # ------------------------------------------------------------------ state and derivatives

    def save_state(self) -> fmi2FMUstate:
        """Snapshot of the FMU (``fmi2GetFMUstate``); free it with ``free_state``."""
        state = fmi2FMUstate()
        self._call("fmi2GetFMUstate", ctypes.byref(state))
        return state

    def save_state_into(self, state: fmi2FMUstate) -> None:
        """Overwrite an existing snapshot (no allocation: use in the hot loop)."""
        self.messages.clear()
        status = self._get_state(self._c, ctypes.byref(state))
        if status > 1:
            self._check(status, "fmi2GetFMUstate")

    def restore_state(self, state: fmi2FMUstate) -> None:
        """Return to a snapshot (``fmi2SetFMUstate``); the time is part of what the caller keeps."""
        self.messages.clear()
        status = self._set_state(self._c, state)
        if status > 1:
            self._check(status, "fmi2SetFMUstate")

    def free_state(self, state: fmi2FMUstate) -> None:
        """Release a snapshot."""
        self._call("fmi2FreeFMUstate", ctypes.byref(state))

    def serialize_state(self, state: fmi2FMUstate) -> bytes:
        """Snapshot as bytes (``fmi2SerializeFMUstate``)."""
        return bytes(self._fmu.serializeFMUstate(state))

    def deserialize_state(self, data: bytes) -> fmi2FMUstate:
        """Snapshot from bytes (``fmi2DeSerializeFMUstate``)."""
        return self._fmu.deSerializeFMUstate(data)

    def step_sensitivity(self, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(dz/dF, dvz/dF)`` at the end of the next step of size ``dt`` w.r.t. that step's
        wheel forces, each (n_wheels, n_wheels), from ``fmi2GetDirectionalDerivative``
        (meaning documented in docs/vehicle-fmu-contract.md; ``jacobian_step`` is set to dt)."""
        if not self.has_derivatives:
            msg = f"{self.path}: providesDirectionalDerivative is false"
            raise FmuError(msg)
        if "jacobian_step" in self._vars:
            self.set_parameters({"jacobian_step": dt})
        nw = self.n_wheels
        fn = self._fmu.dll.fmi2GetDirectionalDerivative
        dz = np.empty((nw, nw))
        dvz = np.empty((nw, nw))
        seed = np.ctypeslib.as_array(self._seed)
        res = np.ctypeslib.as_array(self._dd)
        for j in range(nw):
            seed[:] = 0.0
            seed[j] = 1.0
            self.messages.clear()
            self._check(
                fn(self._c, self._vr_out, 2 * nw, self._vr_f, nw, self._seed, self._dd),
                "fmi2GetDirectionalDerivative",
            )
            dz[:, j] = res[:nw]
            dvz[:, j] = res[nw:]
        return dz, dvz

    def compliance(self, dt: float) -> NDArray[np.float64]:
        """``S[i, j] = d z_i(t+dt) / d F_j(t+dt)`` of the next step (m/N)."""
        return self.step_sensitivity(dt)[0]
