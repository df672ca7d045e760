"""The version-neutral vehicle FMU slave: one class for FMI 2.0 and FMI 3.0 alike.

A :class:`FmuSlave` is one initialised instance of a Co-Simulation FMU whose variables come
from a resolved mapping (:mod:`cosim.fmu.mapping`; the built-in train uses the contract's
own names through :func:`~cosim.fmu.mapping.contract_mapping`). Value references are resolved
once, inputs and outputs live in preallocated ctypes buffers, unit factors are applied on the
way in and out, and every FMI call goes through one chokepoint that raises
:class:`~cosim.fmu.errors.FmuCallError` (instance = the FMU's file name, so messages name the
file). Outputs are checked for NaN / inf after every step: :class:`FmuOutputError` names the
file, the variable and the time.

The slave owns its communication time: :meth:`do_step` advances it, a :class:`Snapshot`
keeps it with the FMU state and :meth:`restore_state` puts both back, so no caller keeps
time by hand.

What differs between FMI versions (instantiation, initialisation, setting parameters by
type, the argument lists of the hot calls, termination) is in the back ends
:class:`cosim.fmu.fmi2.Fmi2Slave` and :class:`cosim.fmu.fmi3.Fmi3Slave`; the functions come
from one table per version (:mod:`cosim.fmu.functions`). :func:`cosim.fmu.open_slave` picks
the back end from ``fmiVersion``.
"""

from __future__ import annotations

import ctypes
import logging
import math
import shutil
import struct
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
from fmpy import extract
from numpy.typing import NDArray

from cosim.fmu.capabilities import Capabilities, capabilities
from cosim.fmu.errors import FmuCallError, FmuError, read_description
from cosim.fmu.functions import STEP_DERIVATIVE_SYMBOL, Functions
from cosim.fmu.mapping import Port, ResolvedMapping

__all__ = ["LEVELS", "Clock", "FmuOutputError", "FmuSlave", "Snapshot"]

log = logging.getLogger(__name__)

LEVELS = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.WARNING}
"""FMI status of a log message -> logging level (error and fatal: ERROR)."""


class FmuOutputError(FmuError):
    """An FMU output that is not finite after a step (the run stops there)."""


@dataclass(slots=True)
class Clock:
    """The communication time as ``base + n * step``: ``n`` steps of one size from ``base``.

    Counting steps instead of summing them keeps the time of step k at exactly ``k * dt``
    (the master's ``step * dt``), not a sum that drifts by a rounding error per step.
    """

    base: float = 0.0
    step: float = 0.0
    n: int = 0

    @property
    def time(self) -> float:
        return self.base + self.n * self.step if self.n else self.base

    def advance(self, dt: float) -> None:
        if dt != self.step:
            self.base, self.step, self.n = self.time, dt, 0
        self.n += 1


@dataclass(slots=True)
class Snapshot:
    """An FMU state (``fmi2FMUstate`` / ``fmi3FMUState``) and the time it was taken at."""

    handle: Any
    clock: Clock

    @property
    def time(self) -> float:
        return self.clock.time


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
        self.unit_scale = bool(np.all(self.scale == 1.0))
        """Every factor is 1 (SI, no sign change): values pass unconverted."""
        self.single_unit = len(self.ports) == 1 and self.unit_scale
        """One port in SI: inputs are copied into the buffer as they are."""
        self.names = [name for p in ports for name in p.names]
        starts = np.cumsum([0] + [len(p.value_references) for p in ports])
        self.slices = {
            p.role: slice(int(a), int(b))
            for p, a, b in zip(ports, starts[:-1], starts[1:], strict=True)
        }


class FmuSlave:
    """One initialised instance of a vehicle FMU described by a resolved mapping.

    Args:
        fmu_path: the ``.fmu`` file (FMI 2.0 or 3.0 Co-Simulation, per back end).
        mapping: the mapping resolved against this FMU.
        inputs: input roles in the order :meth:`set_inputs` takes them.
        outputs: output roles in the order :meth:`get_outputs` returns them (roles the
            mapping leaves out are skipped).
        parameters: start values by FMU variable name, set before initialisation.
        instance_name: name in FMU log messages and errors (default: the file name).
        start_time: time of the first communication point, s.
        check_outputs: check every output read to be finite (FmuOutputError naming it).
            Off only for the built-in train, whose outputs are finite whenever its inputs
            are (it refuses non-finite inputs; the schemes check every step's penetration):
            the check is a tenth of its step's cost.

    Raises:
        FmuError: not a Co-Simulation FMU of the back end's version, unknown parameter.
        FmuCallError: an FMI call failed (the FMU's own message is included).
    """

    fmi_version = ""
    """"2.0" or "3.0" (the back end's)."""
    _table: Mapping[str, tuple[str, list[Any]]] = {}
    _state_type: Any = ctypes.c_void_p

    def __init__(
        self,
        fmu_path: Path | str,
        mapping: ResolvedMapping,
        inputs: Sequence[str],
        outputs: Sequence[str],
        parameters: Mapping[str, float] | None = None,
        *,
        instance_name: str | None = None,
        start_time: float = 0.0,
        check_outputs: bool = True,
    ) -> None:
        self.path = Path(fmu_path)
        self.check_outputs = check_outputs
        self.mapping = mapping
        self.n_wheels = mapping.n_wheels
        self.n_cars = mapping.n_cars
        self.instance = instance_name or self.path.name
        self.messages: deque[str] = deque(maxlen=20)
        self.md = read_description(self.path)
        cs = self.md.coSimulation
        if self.md.fmiVersion != self.fmi_version or cs is None:
            why = (
                "Model Exchange only"
                if cs is None and self.md.modelExchange is not None
                else f"fmiVersion {self.md.fmiVersion}"
            )
            msg = f"{self.path}: not an FMI {self.fmi_version} Co-Simulation FMU ({why})"
            raise FmuError(msg)
        self.capabilities: Capabilities = capabilities(self.path, self.md)
        self._vars = {v.name: v for v in self.md.modelVariables}
        self._in = _Buffer([mapping.ports[r] for r in inputs])
        self.output_roles = [r for r in outputs if r in mapping.ports]
        self._out = _Buffer([mapping.ports[r] for r in self.output_roles])
        self._c: Any = None
        self._fmu: Any = None
        self._clock = Clock(start_time)
        self._unzip = extract(str(self.path))
        try:
            self._instantiate(cs.modelIdentifier)
        except FmuCallError:
            self._cleanup_dir()
            raise
        self.functions: Functions = self._bind()
        fn = self.functions.fn
        self._set_real, self._get_real, self._do_step = (
            fn["set_real"],
            fn["get_real"],
            fn["do_step"],
        )
        # the hot calls' argument tuples, made once (their layout is the version's)
        self._in_args = self._io_args(self._in)
        self._out_args = self._io_args(self._out)
        self._initialise(start_time, parameters or {})

    # ------------------------------------------------------------------ back end hooks

    def _instantiate(self, model_identifier: str) -> None:
        """Load the binary (fmpy), instantiate; set ``_fmu`` and ``_c``."""
        raise NotImplementedError

    def _load(self, slave: Any, model_identifier: str, function: str, **kwargs: Any) -> None:
        """``_instantiate``'s common part: the fmpy ``slave`` class loads the binary, its
        ``instantiate(**kwargs)`` calls the version's ``function``; a failure is an
        :class:`FmuCallError` naming it, with the FMU's messages."""
        self._fmu = slave(
            guid=self.md.guid,
            unzipDirectory=self._unzip,
            modelIdentifier=model_identifier,
            instanceName=self.instance,
        )
        try:
            self._fmu.instantiate(**kwargs)
        except Exception as exc:
            raise FmuCallError(function, 3, self.instance, list(self.messages)) from exc
        self._c = self._fmu.component

    def _bind(self) -> Functions:
        from cosim.fmu.functions import bind

        return bind(self._fmu.dll, self._table)

    def _io_args(self, buffer: _Buffer) -> tuple[Any, ...]:
        """Arguments of the get/set-real call for ``buffer`` after the component."""
        raise NotImplementedError

    def _initialise(self, start_time: float, parameters: Mapping[str, float]) -> None:
        """The version's initialisation calls (:meth:`_initialisation`); on any failure the
        instance is closed before the error goes on."""
        try:
            self._initialisation(start_time, parameters)
        except BaseException:
            self.close()
            raise

    def _initialisation(self, start_time: float, parameters: Mapping[str, float]) -> None:
        """Parameters, initialisation mode in and out, in the version's order."""
        raise NotImplementedError

    def _step(self, time: float, dt: float) -> int:
        """One raw doStep from ``time``; the status."""
        raise NotImplementedError

    def _after_step(self) -> None:
        """Version-specific checks after a successful step (FMI 3.0: early return)."""

    def _free_instance(self) -> None:
        self._fmu.freeInstance()

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set scalar variables by name (parameters before initialisation)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ plumbing

    def _logger_text(self, status: int, message: Any) -> None:
        """The FMU's log: kept for the errors we raise, and passed to ``logging``."""
        text = (message or b"").decode("utf-8", "replace")
        self.messages.append(text)
        log.log(LEVELS.get(status, logging.ERROR), "%s: %s", self.instance, text)

    def _check(self, status: int, function: str) -> None:
        """The chokepoint: raise FmuCallError for error, fatal or an illegal status."""
        if status > 1:
            messages = list(self.messages)
            self.messages.clear()
            raise FmuCallError(function, status, self.instance, messages)

    def _require_variables(self, names: Iterable[str]) -> None:
        """Raise :class:`FmuError` naming every one of ``names`` the FMU does not have."""
        unknown = sorted(set(names) - set(self._vars))
        if unknown:
            msg = f"{self.path}: no variable named {', '.join(map(repr, unknown))}"
            raise FmuError(msg)

    def _call(self, function: str, *args: Any) -> None:
        """Call an FMI function by name through the chokepoint."""
        self.messages.clear()
        self._check(getattr(self._fmu.dll, function)(self._c, *args), function)

    def _role_call(self, role: str, *args: Any) -> None:
        """Call a table function by role through the chokepoint."""
        f = self.functions.fn[role]
        name = self.functions.name[role]
        if f is None:
            msg = f"{self.path}: the binary does not export {name}"
            raise FmuError(msg)
        self.messages.clear()
        self._check(f(self._c, *args), name)

    def _cleanup_dir(self) -> None:
        if self._unzip:
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = ""

    @property
    def time(self) -> float:
        """Communication time of the current state (s): advanced by :meth:`do_step`, put
        back by :meth:`restore_state`."""
        return self._clock.time

    @time.setter
    def time(self, value: float) -> None:
        self._clock = Clock(float(value))

    @property
    def can_rollback(self) -> bool:
        """The FMU gets and sets its state (``canGetAndSetFMUstate`` / ``...FMUState``)."""
        return self.capabilities.can_rollback

    @property
    def has_derivatives(self) -> bool:
        """The FMU provides FMI directional derivatives (instantaneous, FMI semantics)."""
        return self.capabilities.directional_derivatives

    @property
    def has_step_derivatives(self) -> bool:
        """The binary exports the contract's step Jacobian (``STEP_DERIVATIVE_SYMBOL``)."""
        return self.functions.step_derivative is not None

    @property
    def component(self) -> Any:
        """The instance pointer (for extra C symbols of the built-in train)."""
        return self._c

    @property
    def dll(self) -> ctypes.CDLL:
        """The loaded FMU binary."""
        return self._fmu.dll

    # ------------------------------------------------------------------ values

    def read(self, role: str) -> NDArray[np.float64]:
        """Values of a mapped role in SI (slow path: geometry, checks)."""
        port = self.mapping.ports[role]
        buffer = _Buffer([port])
        self.messages.clear()
        self._check(
            self._get_real(self._c, *self._io_args(buffer)), self.functions.name["get_real"]
        )
        return buffer.array.copy() * port.scale

    def reader(self, roles: Sequence[str]) -> Any:
        """A function reading the mapped ``roles`` (in SI, checked finite) in one call, with
        its own preallocated buffer: for outputs wanted only now and then (car
        accelerations), outside the hot :meth:`get_outputs`."""
        buffer = _Buffer([self.mapping.ports[r] for r in roles if r in self.mapping.ports])
        args = self._io_args(buffer)
        name = self.functions.name["get_real"]

        def read() -> NDArray[np.float64]:
            status = self._get_real(self._c, *args)
            if status > 1:
                self._check(status, name)
            return self._checked(buffer)

        return read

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
        if self._in.single_unit and len(values) == 1:
            a[:] = values[0]
        else:
            for port, v in zip(self._in.ports, values, strict=True):
                s = self._in.slices[port.role]
                a[s] = v
                if port.scale != 1.0:
                    a[s] /= port.scale
        status = self._set_real(self._c, *self._in_args)
        if status > 1:
            self._check(status, self.functions.name["set_real"])

    def do_step(self, dt: float) -> None:
        """Advance from ``self.time`` to ``self.time + dt``."""
        self.messages.clear()
        c = self._clock
        status = self._step(c.base + c.n * c.step if c.n else c.base, dt)
        if status > 1:
            self._check(status, f"{self.functions.name['do_step']} at t = {self.time:.6g} s")
        self._after_step()
        c = self._clock
        if dt == c.step:
            c.n += 1
        else:
            c.advance(dt)

    def step_io(self, dt: float, *inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`set_inputs`, :meth:`do_step`, :meth:`get_outputs` in one call: the hot loop
        (the same calls and checks, inlined)."""
        b = self._in
        if b.single_unit and len(inputs) == 1:
            b.array[:] = inputs[0]
            status = self._set_real(self._c, *self._in_args)
            if status > 1:
                self._check(status, self.functions.name["set_real"])
        else:
            self.set_inputs(*inputs)
        self.messages.clear()
        c = self._clock
        status = self._step(c.base + c.n * c.step if c.n else c.base, dt)
        if status > 1:
            self._check(status, f"{self.functions.name['do_step']} at t = {self.time:.6g} s")
        self._after_step()
        if dt == c.step:
            c.n += 1
        else:
            c.advance(dt)
        status = self._get_real(self._c, *self._out_args)
        if status > 1:
            self._check(status, self.functions.name["get_real"])
        return self._checked(self._out)

    def get_outputs(self) -> NDArray[np.float64]:
        """All mapped outputs in SI (a new array), checked to be finite."""
        status = self._get_real(self._c, *self._out_args)
        if status > 1:
            self._check(status, self.functions.name["get_real"])
        return self._checked_outputs()

    def _checked_outputs(self) -> NDArray[np.float64]:
        """The output buffer in SI (a new array); FmuOutputError naming a non-finite one."""
        return self._checked(self._out)

    def _checked(self, buffer: _Buffer) -> NDArray[np.float64]:
        """A new, read-only array of ``buffer``'s values in SI; FmuOutputError naming the
        first value that is not finite."""
        raw = buffer.array
        values = raw.copy() if buffer.unit_scale else raw * buffer.scale
        values.flags.writeable = False  # callers share it (views, saved states): never edit
        # a sum of squares is finite iff every term is (short of overflow): one scalar test
        if (
            self.check_outputs
            and not math.isfinite(values @ values)
            and not np.isfinite(values).all()
        ):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            msg = (
                f"{self.path}: output {buffer.names[bad]!r} = {raw[bad]} "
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

    def save_state(self) -> Snapshot:
        """Snapshot of the FMU and its time; free it with :meth:`free_state`."""
        self._need_state()
        handle = self._state_type()
        self._role_call("get_state", ctypes.byref(handle))
        c = self._clock
        return Snapshot(handle, Clock(c.base, c.step, c.n))

    def save_state_into(self, snapshot: Snapshot) -> None:
        """Overwrite an existing snapshot (no allocation: for the hot loop)."""
        self.messages.clear()
        status = self.functions.fn["get_state"](self._c, ctypes.byref(snapshot.handle))
        if status > 1:
            self._check(status, self.functions.name["get_state"])
        c, k = self._clock, snapshot.clock
        k.base, k.step, k.n = c.base, c.step, c.n

    def restore_state(self, snapshot: Snapshot) -> None:
        """Return to a snapshot: the FMU's state and the communication time."""
        self.messages.clear()
        status = self.functions.fn["set_state"](self._c, snapshot.handle)
        if status > 1:
            self._check(status, self.functions.name["set_state"])
        c, k = self._clock, snapshot.clock
        c.base, c.step, c.n = k.base, k.step, k.n

    def free_state(self, snapshot: Snapshot) -> None:
        """Release a snapshot."""
        self._role_call("free_state", ctypes.byref(snapshot.handle))

    def serialize_state(self, snapshot: Snapshot) -> bytes:
        """Snapshot as bytes: its time (8 bytes, little-endian double), then the FMU's own."""
        return struct.pack("<d", snapshot.time) + bytes(
            self._fmu.serializeFMUstate(snapshot.handle)
            if self.fmi_version == "2.0"
            else self._fmu.serializeFMUState(snapshot.handle)
        )

    def deserialize_state(self, data: bytes) -> Snapshot:
        """Snapshot from :meth:`serialize_state`'s bytes."""
        (time,) = struct.unpack_from("<d", data)
        body = data[8:]
        if self.fmi_version == "2.0":
            handle = self._fmu.deSerializeFMUstate(body)
        else:
            handle = self._fmu.deserializeFMUState(body)
        return Snapshot(handle, Clock(time))

    # ------------------------------------------------------------------ derivatives

    def _jacobian(self, out_roles: Sequence[str], in_role: str, call: Any, name: str) -> NDArray:
        """``d out / d in`` in SI, rows of ``out_roles`` stacked, one call per column;
        ``call(vo, no, vi, ni, seed, res)``."""
        out = _Buffer([self.mapping.ports[r] for r in out_roles])
        pi = self.mapping.ports[in_role]
        ni = len(pi.value_references)
        vi = (ctypes.c_uint * ni)(*pi.value_references)
        seed = (ctypes.c_double * ni)()
        seed_np = np.ctypeslib.as_array(seed)
        jac = np.empty((out.n, ni))
        for j in range(ni):
            seed_np[:] = 0.0
            seed_np[j] = 1.0
            self.messages.clear()
            self._check(call(out.vr, out.n, vi, ni, seed, out.buf), name)
            jac[:, j] = out.array
        return jac * (out.scale / pi.scale)[:, None]

    def directional_derivative(self, out_role: str, in_role: str) -> NDArray[np.float64]:
        """``d out / d in`` in SI from the FMU's FMI directional derivative."""
        if not self.has_derivatives:
            msg = f"{self.path}: {self.capabilities.names[2]} is false"
            raise FmuError(msg)
        return self._jacobian(
            [out_role],
            in_role,
            self._derivative_call,
            self.functions.name["directional_derivative"],
        )

    def _derivative_call(self, vo: Any, no: int, vi: Any, ni: int, seed: Any, res: Any) -> int:
        raise NotImplementedError

    def step_derivative(
        self, out_role: str | Sequence[str], in_role: str, dt: float
    ) -> NDArray[np.float64]:
        """``d out(t+dt) / d in(t+dt)`` over the next step of size ``dt`` in SI, from the
        FMU's own step Jacobian (``cosim_step_directional_derivative``); state unchanged.
        Several output roles give their rows stacked (one call per column for all)."""
        roles = [out_role] if isinstance(out_role, str) else list(out_role)
        fn = self.functions.step_derivative
        if fn is None:
            msg = f"{self.path}: the binary does not export {STEP_DERIVATIVE_SYMBOL}"
            raise FmuError(msg)
        h = ctypes.c_double(dt)

        def call(vo: Any, no: int, vi: Any, ni: int, seed: Any, res: Any) -> int:
            return fn(self._c, h, vo, no, vi, ni, seed, res)

        return self._jacobian(roles, in_role, call, STEP_DERIVATIVE_SYMBOL)

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted files (idempotent)."""
        if self._c is not None:
            try:
                self.functions.fn["terminate"](self._c)
                self._free_instance()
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
