"""Hot-loop wrapper of any FMI 3.0 Co-Simulation vehicle FMU through a resolved mapping.

The FMI 3.0 counterpart of :class:`~cosim.fmu.mapped.MappedSlave` (same public methods, same
buffers and unit factors, same output checks), on fmpy's :class:`fmpy.fmi3.FMU3Slave`:
``fmi3GetFloat64`` / ``fmi3SetFloat64`` with the value references resolved once,
``fmi3DoStep`` with preallocated out-arguments (an FMU that asks to terminate or returns
early makes the step fail with a message), ``fmi3GetFMUState`` / ``fmi3SetFMUState`` /
``fmi3FreeFMUState`` and ``fmi3GetDirectionalDerivative``. Every call goes through the
inherited chokepoint (:class:`~cosim.fmu.errors.FmuCallError`: function, status, instance =
the FMU's file name, the FMU's messages).

Instantiated without event mode and without early return, so after
``fmi3ExitInitializationMode`` the FMU is in step mode for the whole run.
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi3 import FMU3Slave, fmi3FMUState
from numpy.typing import NDArray

from cosim.fmu.errors import FmuCallError, FmuError
from cosim.fmu.fmi2_base import LEVELS as _LEVELS
from cosim.fmu.mapped import MappedSlave
from cosim.fmu.mapping import ResolvedMapping

__all__ = ["MappedSlave3"]

log = logging.getLogger(__name__)

#: FMI 3.0 scalar type -> (setter, ctypes type) for parameters set by name.
_SETTERS: dict[str, tuple[str, Any]] = {
    "Float64": ("fmi3SetFloat64", ctypes.c_double),
    "Float32": ("fmi3SetFloat32", ctypes.c_float),
    "Int8": ("fmi3SetInt8", ctypes.c_int8),
    "UInt8": ("fmi3SetUInt8", ctypes.c_uint8),
    "Int16": ("fmi3SetInt16", ctypes.c_int16),
    "UInt16": ("fmi3SetUInt16", ctypes.c_uint16),
    "Int32": ("fmi3SetInt32", ctypes.c_int32),
    "UInt32": ("fmi3SetUInt32", ctypes.c_uint32),
    "Int64": ("fmi3SetInt64", ctypes.c_int64),
    "UInt64": ("fmi3SetUInt64", ctypes.c_uint64),
    "Boolean": ("fmi3SetBoolean", ctypes.c_bool),
}


class MappedSlave3(MappedSlave):
    """One initialised instance of an FMI 3.0 Co-Simulation vehicle FMU (see the base class
    for the arguments)."""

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
        cs = self._describe(fmu_path, mapping, inputs, outputs, "3.0")
        self._fmu = FMU3Slave(
            guid=self.md.guid,
            unzipDirectory=self._unzip,
            modelIdentifier=cs.modelIdentifier,
            instanceName=self.instance,
        )
        try:
            self._fmu.instantiate(logMessage=self._logger)
        except Exception as exc:
            self._cleanup_dir()
            raise FmuCallError(
                "fmi3InstantiateCoSimulation", 3, self.instance, list(self.messages)
            ) from exc
        self._c = self._fmu.component
        dll = self._fmu.dll
        # fmpy has set argtypes / restype (c_int status) on these symbols already.
        self._set_real, self._get_real, self._do_step = (
            dll.fmi3SetFloat64,
            dll.fmi3GetFloat64,
            dll.fmi3DoStep,
        )
        # No state is set before the current point only when the FMU cannot roll back.
        self._no_rollback = ctypes.c_bool(not self.can_rollback)
        self._event = ctypes.c_bool()
        self._terminate = ctypes.c_bool()
        self._early = ctypes.c_bool()
        self._last = ctypes.c_double()
        self._step_out = (
            ctypes.byref(self._event),
            ctypes.byref(self._terminate),
            ctypes.byref(self._early),
            ctypes.byref(self._last),
        )
        self.time = start_time
        try:
            self.set_parameters(parameters or {})
            self._call(
                "fmi3EnterInitializationMode",
                False,
                ctypes.c_double(0.0),
                ctypes.c_double(start_time),
                False,
                ctypes.c_double(0.0),
            )
            self._call("fmi3ExitInitializationMode")
        except BaseException:
            self.close()
            raise

    def _logger(self, env: Any, status: int, category: Any, message: Any) -> None:
        text = (message or b"").decode("utf-8", "replace")
        self.messages.append(text)
        log.log(_LEVELS.get(status, logging.ERROR), "%s: %s", self.instance, text)

    # ------------------------------------------------------------------ values

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set scalar Float / Int / UInt / Boolean variables by name."""
        unknown = sorted(set(values) - set(self._vars))
        if unknown:
            msg = f"{self.path}: no variable named {', '.join(map(repr, unknown))}"
            raise FmuError(msg)
        for name, value in values.items():
            v = self._vars[name]
            if v.type not in _SETTERS or v.dimensions:
                kind = f"an array of {v.type}" if v.dimensions else f"of type {v.type}"
                msg = f"{self.path}: {name} is {kind}; cannot set it"
                raise FmuError(msg)
            function, ctype = _SETTERS[v.type]
            if not v.type.startswith("Float") and float(value) != int(value):
                msg = f"{self.path}: {name} = {value!r} must be an integer"
                raise FmuError(msg)
            number = float(value) if v.type.startswith("Float") else int(value)
            vr = (ctypes.c_uint * 1)(v.valueReference)
            self._call(function, vr, 1, (ctype * 1)(number), 1)

    def read(self, role: str) -> NDArray[np.float64]:
        """Values of a mapped role in SI (slow path: geometry, checks)."""
        port = self.mapping.ports[role]
        n = len(port.value_references)
        vrs = (ctypes.c_uint * n)(*port.value_references)
        out = (ctypes.c_double * n)()
        self.messages.clear()
        self._check(self._get_real(self._c, vrs, n, out, n), "fmi3GetFloat64")
        return np.array(out[:], dtype=np.float64) * port.scale

    # ------------------------------------------------------------------ hot loop

    def set_inputs(self, *values: NDArray[np.float64]) -> None:
        """Inputs (SI) in the order given at construction, converted to the FMU's units."""
        a = self._in.array
        for port, v in zip(self._in.ports, values, strict=True):
            s = self._in.slices[port.role]
            a[s] = v
            if port.scale != 1.0:
                a[s] /= port.scale
        n = self._in.n
        status = self._set_real(self._c, self._in.vr, n, self._in.buf, n)
        if status > 1:
            self._check(status, "fmi3SetFloat64")

    def do_step(self, dt: float) -> None:
        """Advance from ``self.time`` to ``self.time + dt``; an FMU that returns early or asks
        to terminate fails the step (FmuError naming the time)."""
        self.messages.clear()
        status = self._do_step(self._c, self.time, dt, self._no_rollback, *self._step_out)
        if status > 1:
            self._check(status, f"fmi3DoStep at t = {self.time:.6g} s")
        if self._terminate.value or self._early.value:
            why = "asked to terminate" if self._terminate.value else "returned early"
            msg = (
                f"{self.path}: fmi3DoStep at t = {self.time:.6g} s {why} "
                f"(last successful time {self._last.value:.6g} s)"
            )
            raise FmuError(msg)
        self.time += dt

    def get_outputs(self) -> NDArray[np.float64]:
        """All mapped outputs in SI (a new array), checked to be finite."""
        n = self._out.n
        status = self._get_real(self._c, self._out.vr, n, self._out.buf, n)
        if status > 1:
            self._check(status, "fmi3GetFloat64")
        return self._checked_outputs()

    # ------------------------------------------------------------------ state

    _state_type = fmi3FMUState
    _get_state_fn = "fmi3GetFMUState"
    _set_state_fn = "fmi3SetFMUState"
    _free_state_fn = "fmi3FreeFMUState"
    _derivative_fn = "fmi3GetDirectionalDerivative"

    def _derivative_call(self, fn: Any, vo: Any, no: int, vi: Any, ni: int, seed: Any, res: Any):
        return fn(self._c, vo, no, vi, ni, seed, ni, res, no)

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted files (idempotent)."""
        if self._c is not None:
            try:
                self._fmu.dll.fmi3Terminate(self._c)
                self._fmu.freeInstance()
            finally:
                self._c = None
                self._cleanup_dir()
