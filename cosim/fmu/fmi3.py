"""FMI 3.0 back end of :class:`cosim.fmu.base.FmuSlave` (fmpy's ``FMU3Slave`` loads the binary).

Only what FMI 3.0 does its own way: ``fmi3InstantiateCoSimulation`` without event mode and
without early return (so after ``fmi3ExitInitializationMode`` the FMU is in step mode for the
whole run), the start time given to ``fmi3EnterInitializationMode``, parameters by type
(``fmi3SetFloat64``, ``fmi3SetInt32``...), the array lengths in the get/set calls,
``fmi3DoStep``'s out-arguments (an FMU that asks to terminate or returns early fails the step
with a message), freeing the instance.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

from fmpy.fmi3 import FMU3Slave, fmi3FMUState

from cosim.fmu.base import FmuSlave, _Buffer
from cosim.fmu.errors import FmuError
from cosim.fmu.functions import FMI3

__all__ = ["Fmi3Slave"]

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


class Fmi3Slave(FmuSlave):
    """An FMI 3.0 Co-Simulation vehicle FMU (arguments: :class:`~cosim.fmu.base.FmuSlave`)."""

    fmi_version = "3.0"
    _table = FMI3
    _state_type = fmi3FMUState

    def _instantiate(self, model_identifier: str) -> None:
        self._load(FMU3Slave, model_identifier, "fmi3InstantiateCoSimulation",
                   logMessage=self._logger)  # fmt: skip
        # No state is set before the current point only when the FMU cannot roll back.
        self._no_rollback = ctypes.c_bool(not self.capabilities.can_rollback)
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

    def _logger(self, env: Any, status: int, category: Any, message: Any) -> None:
        self._logger_text(status, message)

    def _io_args(self, buffer: _Buffer) -> tuple[Any, ...]:
        return (buffer.vr, buffer.n, buffer.buf, buffer.n)

    def _initialisation(self, start_time: float, parameters: Mapping[str, float]) -> None:
        self.set_parameters(parameters)
        self._call(
            "fmi3EnterInitializationMode",
            False,
            ctypes.c_double(0.0),
            ctypes.c_double(start_time),
            False,
            ctypes.c_double(0.0),
        )
        self._call("fmi3ExitInitializationMode")

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set scalar Float / Int / UInt / Boolean variables by name."""
        self._require_variables(values)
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

    def _step(self, time: float, dt: float) -> int:
        return self._do_step(self._c, time, dt, self._no_rollback, *self._step_out)

    def _after_step(self) -> None:
        if self._terminate.value or self._early.value:
            why = "asked to terminate" if self._terminate.value else "returned early"
            msg = (
                f"{self.path}: fmi3DoStep at t = {self.time:.6g} s {why} "
                f"(last successful time {self._last.value:.6g} s)"
            )
            raise FmuError(msg)

    def _derivative_call(self, vo: Any, no: int, vi: Any, ni: int, seed: Any, res: Any) -> int:
        fn = self.functions.fn["directional_derivative"]
        return fn(self._c, vo, no, vi, ni, seed, ni, res, no)
