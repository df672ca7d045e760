"""What every FMI 2.0 slave of ours shares: the logger, the call chokepoint, parameters,
lifetime. The built-in contract slave (:mod:`cosim.fmu.slave`) and the mapped slave
(:mod:`cosim.fmu.mapped`) differ only in how they find and buffer their variables.
"""

from __future__ import annotations

import ctypes
import logging
import shutil
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from fmpy import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from cosim.fmu.errors import FmuCallError, FmuError

log = logging.getLogger(__name__)

LEVELS = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.WARNING}
"""FMI status of a log message -> logging level (error and fatal: ERROR)."""


class Fmi2Base:
    """Plumbing of one FMI 2.0 instance; subclasses set ``path``, ``instance``, ``_vars``,
    ``_fmu`` (fmpy's FMU2Slave), ``_c`` (the component) and ``_unzip``."""

    path: Path
    instance: str
    messages: deque[str]
    _vars: dict[str, Any]
    _fmu: Any
    _c: Any
    _unzip: str

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        """Callbacks whose logger keeps the FMU's last messages for the errors we raise."""

        def logger(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
            text = (message or b"").decode("utf-8", "replace")
            self.messages.append(text)
            log.log(LEVELS.get(status, logging.ERROR), "%s: %s", self.instance, text)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        return cb

    def _check(self, status: int, function: str) -> None:
        """The chokepoint: raise FmuCallError for error, fatal or an illegal status."""
        if status > 1:
            messages = list(self.messages)
            self.messages.clear()
            raise FmuCallError(function, status, self.instance, messages)

    def _call(self, function: str, *args: Any) -> None:
        self.messages.clear()
        self._check(getattr(self._fmu.dll, function)(self._c, *args), function)

    def _initialise(self, start_time: float, parameters: Mapping[str, float]) -> None:
        """Set up the experiment, set the parameters, pass initialisation (or close)."""
        try:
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
        except BaseException:
            self.close()
            raise

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set Real / Integer / Boolean variables by name (parameters before initialisation)."""
        unknown = sorted(set(values) - set(self._vars))
        if unknown:
            msg = f"{self.path}: no variable named {', '.join(map(repr, unknown))}"
            raise FmuError(msg)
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

    def _cleanup_dir(self) -> None:
        if self._unzip:
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = ""

    @property
    def component(self) -> Any:
        """The ``fmi2Component`` pointer (for extra C symbols of the built-in train)."""
        return self._c

    @property
    def dll(self) -> ctypes.CDLL:
        """The loaded FMU binary."""
        return self._fmu.dll

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted files (idempotent)."""
        if self._c is not None:
            try:
                self._fmu.dll.fmi2Terminate(self._c)
                self._fmu.freeInstance()
            finally:
                self._c = None
                self._cleanup_dir()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
