"""FMI 2.0 back end of :class:`cosim.fmu.base.FmuSlave` (fmpy's ``FMU2Slave`` loads the binary).

Only what FMI 2.0 does its own way: the callbacks (the logger feeds the slave's message list
and ``logging``), ``fmi2SetupExperiment`` and the initialisation mode, parameters by type
(``fmi2SetReal`` / ``fmi2SetInteger`` / ``fmi2SetBoolean``), the argument layout of the hot
calls, freeing the instance.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
)
from numpy.typing import NDArray

from cosim.fmu.base import FmuSlave, _Buffer
from cosim.fmu.errors import FmuError
from cosim.fmu.functions import FMI2

__all__ = ["Fmi2Slave"]


class Fmi2Slave(FmuSlave):
    """An FMI 2.0 Co-Simulation vehicle FMU (arguments: :class:`~cosim.fmu.base.FmuSlave`)."""

    fmi_version = "2.0"
    _table = FMI2
    _state_type = fmi2FMUstate

    def _instantiate(self, model_identifier: str) -> None:
        def logger(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
            self._logger_text(status, message)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb  # kept alive as long as the instance
        self._load(FMU2Slave, model_identifier, "fmi2Instantiate", callbacks=cb)
        self._log_status_categories()

    def _log_status_categories(self) -> None:
        """Ask for the FMU's error and warning messages (some tools, e.g. pythonfmu, send
        even those only when their log category is enabled): they go into our errors."""
        status = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")
        wanted = [c.name for c in self.md.logCategories if c.name in status]
        if wanted:
            names = (ctypes.c_char_p * len(wanted))(*(n.encode() for n in wanted))
            self._fmu.dll.fmi2SetDebugLogging(self._c, 1, len(wanted), names)

    def _io_args(self, buffer: _Buffer) -> tuple[Any, ...]:
        return (buffer.vr, buffer.n, buffer.buf)

    def _initialisation(self, start_time: float, parameters: Mapping[str, float]) -> None:
        self._call(
            "fmi2SetupExperiment",
            0,
            ctypes.c_double(0.0),
            ctypes.c_double(start_time),
            0,
            ctypes.c_double(0.0),
        )
        self.set_parameters(parameters)
        self._call("fmi2EnterInitializationMode")
        self._call("fmi2ExitInitializationMode")

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set Real / Integer / Boolean variables by name (parameters before initialisation)."""
        self._require_variables(values)
        for name, value in values.items():
            v = self._vars[name]
            vr = (ctypes.c_uint * 1)(v.valueReference)
            if v.type in ("Integer", "Boolean"):
                if float(value) != int(value):
                    msg = f"{self.path}: {name} = {value!r} must be an integer"
                    raise FmuError(msg)
                fn = "fmi2SetInteger" if v.type == "Integer" else "fmi2SetBoolean"
                self._call(fn, vr, 1, (ctypes.c_int * 1)(int(value)))
            elif v.type == "Real":
                self._call("fmi2SetReal", vr, 1, (ctypes.c_double * 1)(float(value)))
            else:
                msg = f"{self.path}: {name} is of type {v.type}; cannot set it"
                raise FmuError(msg)

    def _step(self, time: float, dt: float) -> int:
        return self._do_step(self._c, time, dt, 1)

    def step_io(self, dt: float, *inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`FmuSlave.step_io` for FMI 2.0 with the one-port input inlined (the hot
        loop of the built-in train: same calls, checks and messages)."""
        b = self._in
        if not (b.single_unit and len(inputs) == 1):
            return super().step_io(dt, *inputs)
        b.array[:] = inputs[0]
        status = self._set_real(self._c, *self._in_args)
        if status > 1:
            self._check(status, "fmi2SetReal")
        self.messages.clear()
        c = self._clock
        status = self._do_step(self._c, c.base + c.n * c.step if c.n else c.base, dt, 1)
        if status > 1:
            self._check(status, f"fmi2DoStep at t = {self.time:.6g} s")
        if dt == c.step:
            c.n += 1
        else:
            c.advance(dt)
        status = self._get_real(self._c, *self._out_args)
        if status > 1:
            self._check(status, "fmi2GetReal")
        return self._checked(self._out)

    def _derivative_call(self, vo: Any, no: int, vi: Any, ni: int, seed: Any, res: Any) -> int:
        return self.functions.fn["directional_derivative"](self._c, vo, no, vi, ni, seed, res)
