"""Hot-loop wrapper of any FMI 2.0 Co-Simulation vehicle FMU through a resolved mapping.

FMI 3.0 Co-Simulation FMUs have their own subclass (:mod:`cosim.fmu.mapped3`);
:func:`open_slave` picks the one for the FMU's ``fmiVersion``.

Like :class:`~cosim.fmu.slave.VehicleSlave`, but the variables come from a mapping file
(:mod:`cosim.fmu.mapping`) instead of the contract's names: value references are resolved
once, inputs and outputs live in preallocated ctypes buffers, unit factors are applied on the
way in and out, and every FMI call goes through one chokepoint that raises
:class:`~cosim.fmu.errors.FmuCallError` (instance = the FMU's file name, so messages name
the file). Outputs are checked for NaN / inf after every step: :class:`FmuOutputError`
names the file, the variable and the time.
"""

from __future__ import annotations

import ctypes
import logging
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2FMUstate,
)
from numpy.typing import NDArray

from cosim.fmu.capabilities import capabilities
from cosim.fmu.errors import FmuCallError, FmuError
from cosim.fmu.fmi2_base import Fmi2Base
from cosim.fmu.mapping import Port, ResolvedMapping

__all__ = ["FmuOutputError", "MappedSlave", "open_slave"]

log = logging.getLogger(__name__)


class FmuOutputError(FmuError):
    """An FMU output that is not finite after a step (the run stops there)."""


class _Buffer:
    """Value references and a ctypes double buffer for an ordered set of ports."""

    def __init__(self, ports: Sequence[Port]) -> None:
        self.ports = list(ports)
        vrs = [vr for p in ports for vr in p.value_references]
        self.n = len(vrs)
        self.vr = (ctypes.c_uint * self.n)(*vrs)
        self.buf = (ctypes.c_double * self.n)()
        self.array = np.ctypeslib.as_array(self.buf) if self.n else np.zeros(0)
        self.scale = np.concatenate(
            [np.full(len(p.value_references), p.scale) for p in ports] or [np.zeros(0)]
        )
        self.names = [name for p in ports for name in p.names]
        starts = np.cumsum([0] + [len(p.value_references) for p in ports])
        self.slices = {
            p.role: slice(int(a), int(b))
            for p, a, b in zip(ports, starts[:-1], starts[1:], strict=True)
        }


class MappedSlave(Fmi2Base):
    """One initialised instance of a vehicle FMU described by a resolved mapping.

    Args:
        fmu_path: the ``.fmu`` file (FMI 2.0 Co-Simulation).
        mapping: the mapping resolved against this FMU.
        inputs: input roles in the order :meth:`set_inputs` takes them.
        outputs: output roles in the order :meth:`get_outputs` returns them.
        parameters: start values by FMU variable name, set before initialisation.
    """

    def __init__(
        self,
        fmu_path: Path | str,
        mapping: ResolvedMapping,
        inputs: Sequence[str],
        outputs: Sequence[str],
        parameters: Mapping[str, float] | None = None,
        *,
        start_time: float = 0.0,
    ) -> None:
        cs = self._describe(fmu_path, mapping, inputs, outputs, "2.0")
        self._callbacks = self._make_callbacks()
        self._fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self._unzip,
            modelIdentifier=cs.modelIdentifier,
            instanceName=self.instance,
        )
        try:
            self._fmu.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            self._cleanup_dir()
            raise FmuCallError("fmi2Instantiate", 3, self.instance, list(self.messages)) from exc
        self._c = self._fmu.component
        dll = self._fmu.dll
        self._set_real, self._get_real, self._do_step = (
            dll.fmi2SetReal,
            dll.fmi2GetReal,
            dll.fmi2DoStep,
        )
        io = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t]
        self._set_real.argtypes = [*io, ctypes.POINTER(ctypes.c_double)]
        self._get_real.argtypes = [*io, ctypes.POINTER(ctypes.c_double)]
        self._do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        for f in (self._set_real, self._get_real, self._do_step):
            f.restype = ctypes.c_int
        self.time = start_time
        self._initialise(start_time, parameters or {})

    # ------------------------------------------------------------------ plumbing

    def _describe(
        self,
        fmu_path: Path | str,
        mapping: ResolvedMapping,
        inputs: Sequence[str],
        outputs: Sequence[str],
        version: str,
    ) -> Any:
        """The version-independent part of construction; the ``<CoSimulation>`` element."""
        self.path = Path(fmu_path)
        self.mapping = mapping
        self.instance = self.path.name
        self.messages: deque[str] = deque(maxlen=20)
        self.md = read_model_description(str(self.path))
        cs = self.md.coSimulation
        if self.md.fmiVersion != version or cs is None:
            msg = (
                f"{self.path}: not an FMI {version} Co-Simulation FMU "
                f"(fmiVersion {self.md.fmiVersion})"
            )
            raise FmuError(msg)
        self.capabilities = capabilities(self.path, self.md)
        self.can_rollback = self.capabilities.can_rollback
        self.has_derivatives = self.capabilities.directional_derivatives
        self._vars = {v.name: v for v in self.md.modelVariables}
        self._in = _Buffer([mapping.ports[r] for r in inputs])
        self._out = _Buffer([mapping.ports[r] for r in outputs if r in mapping.ports])
        self.output_roles = [r for r in outputs if r in mapping.ports]
        self._c: Any = None
        self._unzip = extract(str(self.path))
        return cs

    # ------------------------------------------------------------------ values

    def read(self, role: str) -> NDArray[np.float64]:
        """Values of a mapped role in SI (slow path: geometry, checks)."""
        port = self.mapping.ports[role]
        n = len(port.value_references)
        vrs = (ctypes.c_uint * n)(*port.value_references)
        out = (ctypes.c_double * n)()
        self.messages.clear()
        self._check(self._get_real(self._c, vrs, n, out), "fmi2GetReal")
        return np.array(out[:], dtype=np.float64) * port.scale

    def start_values(self, role: str) -> NDArray[np.float64] | None:
        """Start values of a mapped role in SI, or None if a variable has none."""
        port = self.mapping.ports[role]
        starts = [self._vars[n].start for n in port.names]
        if any(s is None for s in starts):
            return None
        return np.array([float(s) for s in starts]) * port.scale

    # ------------------------------------------------------------------ hot loop

    def set_inputs(self, *values: NDArray[np.float64]) -> None:
        """Inputs (SI) in the order given at construction, converted to the FMU's units."""
        a = self._in.array
        for port, v in zip(self._in.ports, values, strict=True):
            s = self._in.slices[port.role]
            a[s] = v
            if port.scale != 1.0:
                a[s] /= port.scale
        status = self._set_real(self._c, self._in.vr, self._in.n, self._in.buf)
        if status > 1:
            self._check(status, "fmi2SetReal")

    def do_step(self, dt: float) -> None:
        """Advance from ``self.time`` to ``self.time + dt``; then check the outputs."""
        self.messages.clear()
        status = self._do_step(self._c, self.time, dt, 1)
        if status > 1:
            self._check(status, f"fmi2DoStep at t = {self.time:.6g} s")
        self.time += dt

    def get_outputs(self) -> NDArray[np.float64]:
        """All mapped outputs in SI (a new array), checked to be finite."""
        status = self._get_real(self._c, self._out.vr, self._out.n, self._out.buf)
        if status > 1:
            self._check(status, "fmi2GetReal")
        return self._checked_outputs()

    def _checked_outputs(self) -> NDArray[np.float64]:
        """The output buffer in SI (a new array); FmuOutputError naming a non-finite one."""
        values = self._out.array * self._out.scale
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            msg = (
                f"{self.path}: output {self._out.names[bad]!r} = {self._out.array[bad]} "
                f"at t = {self.time:.6g} s is not finite"
            )
            raise FmuOutputError(msg)
        return values

    def output(self, values: NDArray[np.float64], role: str) -> NDArray[np.float64]:
        """The part of :meth:`get_outputs`' array that belongs to ``role``."""
        return values[self._out.slices[role]]

    # ------------------------------------------------------------------ state

    def _need_state(self) -> None:
        if not self.can_rollback:
            msg = f"{self.path}: {self.capabilities.names[0]} is false (no rollback)"
            raise FmuError(msg)

    # the FMI functions and state type of this FMI version (overridden for FMI 3.0)
    _state_type: Any = fmi2FMUstate
    _get_state_fn = "fmi2GetFMUstate"
    _set_state_fn = "fmi2SetFMUstate"
    _free_state_fn = "fmi2FreeFMUstate"
    _derivative_fn = "fmi2GetDirectionalDerivative"

    def save_state(self) -> Any:
        self._need_state()
        state = self._state_type()
        self._call(self._get_state_fn, ctypes.byref(state))
        return state

    def save_state_into(self, state: Any) -> None:
        self._call(self._get_state_fn, ctypes.byref(state))

    def restore_state(self, state: Any) -> None:
        self._call(self._set_state_fn, state)

    def free_state(self, state: Any) -> None:
        self._call(self._free_state_fn, ctypes.byref(state))

    def _derivative_call(self, fn: Any, vo: Any, no: int, vi: Any, ni: int, seed: Any, res: Any):
        return fn(self._c, vo, no, vi, ni, seed, res)

    def directional_derivative(self, out_role: str, in_role: str) -> NDArray[np.float64]:
        """``d out / d in`` in SI from the FMU's directional derivative (one call per column)."""
        if not self.has_derivatives:
            msg = f"{self.path}: {self.capabilities.names[2]} is false"
            raise FmuError(msg)
        po, pi = self.mapping.ports[out_role], self.mapping.ports[in_role]
        no, ni = len(po.value_references), len(pi.value_references)
        vo = (ctypes.c_uint * no)(*po.value_references)
        vi = (ctypes.c_uint * ni)(*pi.value_references)
        seed = (ctypes.c_double * ni)()
        res = (ctypes.c_double * no)()
        jac = np.empty((no, ni))
        fn = getattr(self._fmu.dll, self._derivative_fn)
        for j in range(ni):
            seed[:] = [0.0] * ni
            seed[j] = 1.0
            self.messages.clear()
            status = self._derivative_call(fn, vo, no, vi, ni, seed, res)
            self._check(status, self._derivative_fn)
            jac[:, j] = res[:]
        return jac * (po.scale / pi.scale)


def open_slave(
    fmu_path: Path | str,
    mapping: ResolvedMapping,
    inputs: Sequence[str],
    outputs: Sequence[str],
    parameters: Mapping[str, float] | None = None,
) -> MappedSlave:
    """The mapped slave for the FMU's FMI version (2.0 here, 3.0 in :mod:`cosim.fmu.mapped3`)."""
    version = read_model_description(str(fmu_path), validate=False).fmiVersion
    if version.startswith("3."):
        from cosim.fmu.mapped3 import MappedSlave3

        return MappedSlave3(fmu_path, mapping, inputs, outputs, parameters)
    return MappedSlave(fmu_path, mapping, inputs, outputs, parameters)
