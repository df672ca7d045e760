"""The compiled coupled-step driver: a block of implicit steps in one C call.

The Python loop (:mod:`cosim.coupling.loop` with :class:`~cosim.coupling.schemes.ImplicitScheme`
and :class:`~cosim.coupling.ports.ForcePort`) is the reference; its per-step cost is mostly
the round trips between Python and the compiled sides (about 60 calls per iteration). The
driver (``kernels/driver.c``) does the same arithmetic in the same order for a block of steps:
it calls the vehicle FMU through the function pointers of its loaded binary (any FMI 2
co-simulation FMU the force port accepts: the built-in train or a mapped third-party FMU with
unit factors) and the bridge through its stepper's own compiled kernels, and returns the
block's outputs as arrays for the observers.

What it covers (:func:`unsupported_reason` says why anything else runs in Python): the implicit
scheme with interface Newton and the two absolute/relative measures, a force-driven FMI 2
vehicle with rollback, the modal stepper with its kernels and no external load or the modal
bridge with its track (:class:`~bridge_solver.tracked.TrackedStepper`, slab or ballasted,
with ``track.c``'s kernels: the full step, the lazy repeats and the correction as the stepper
does them), linear (linear, linearised-hertz) and Hertz contact laws, no communication
sub-steps.

Built with gcc on first use and cached by content like the bridge kernels
(:func:`bridge_solver.kernels.build_kernels`).
"""

from __future__ import annotations

import ctypes
import functools
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim.coupling.errors import ConvergenceError, CouplingError
from cosim.coupling.result import StepResult

__all__ = [
    "DRIVER_CHOICES",
    "BlockDriver",
    "StepBlock",
    "check_scheme",
    "driver_kernel",
    "observers_reason",
    "unsupported_reason",
]

log = logging.getLogger(__name__)

SOURCE = Path(__file__).resolve().with_name("kernels") / "driver.c"
DRIVER_CHOICES = ("auto", "compiled", "python")
"""``coupling.driver``: "auto" runs the compiled driver where it covers the configuration."""

_P = ctypes.c_void_p
_N = ctypes.c_ssize_t
_D = ctypes.c_double
_I = ctypes.c_int

# driver.c error codes
_NOT_CONVERGED, _NON_FINITE, _FMU_STATUS, _FMU_OUTPUT, _CAR_OUTPUT, _SINGULAR, _BRIDGE = range(
    1, 8
)
_CALLS = ("set_real", "do_step", "get_real", "get_state", "set_state", "get_real")


class _Driver(ctypes.Structure):
    """``driver`` of ``driver.c`` (same order)."""

    _fields_ = (
        ("component", _P), ("set_real", _P), ("get_real", _P), ("do_step", _P),
        ("get_state", _P), ("set_state", _P), ("fmu_state", _P),
        ("in_vr", _P), ("in_buf", _P), ("in_scale", _P),
        ("out_vr", _P), ("n_out", _N), ("out_buf", _P), ("out_scale", _P),
        ("z_off", _N), ("v_off", _N),
        ("car_vr", _P), ("n_car", _N), ("car_buf", _P), ("car_scale", _P),
        ("check_outputs", _I),
        ("clock_base", _D), ("clock_step", _D), ("clock_n", ctypes.c_longlong),
        ("n", _N), ("delta0", _P), ("offsets", _P), ("lo", _D), ("hi", _D),
        ("law", _I), ("stiffness", _P), ("hertz_g", _D),
        ("max_iterations", _I), ("f_abs", _D), ("f_rel", _D), ("d_abs", _D), ("d_rel", _D),
        ("linear", _I), ("forces", _P), ("previous", _P), ("step", ctypes.c_longlong),
        ("dt", _D),
        ("S", _P), ("group_of", _P), ("n_groups", _N), ("group_start", _P),
        ("group_members", _P),
        ("table", _P), ("m", _N), ("transition", _P), ("flex", _P), ("z", _P),
        ("bridge_time", _D), ("mode_shapes", _P), ("hht_step", _P),
        ("phi_obs", _P), ("n_obs", _N), ("sqrt_flex", _P), ("dsyrk", _P), ("dgesv", _P),
        ("psi", _P), ("same", _P), ("xa", _P), ("offa", _P), ("fa", _P), ("wa", _P),
        ("active", _P), ("coupled", _P), ("group_coupled", _P), ("g_rail", _P), ("gc", _P),
        ("amat", _P), ("piv", _P), ("zsave", _P), ("znew", _P), ("work", _P),
        ("phi_d", _P), ("g_d", _P), ("rep", _P), ("rep_row", _P), ("f_d", _P), ("ipiv", _P),
        ("lu_store", _P), ("lu_offset", _P), ("lu_piv", _P), ("lu_tangent", _P),
        ("lu_valid", _P), ("n_distinct", _N), ("track", _P),
        ("err", _I), ("err_call", _I), ("err_status", _I), ("err_index", _N),
        ("err_value", _D), ("err_norm", _D),
    )  # fmt: skip


class _TrackSide(ctypes.Structure):
    """``track_side`` of ``driver.c``: the tracked bridge (same order)."""

    _fields_ = (
        ("table", _P), ("step", _P), ("correct", _P), ("flexibility", _P),
        ("n_dof", _N), ("nb", _N), ("n_bed", _N), ("alpha", _D),
        ("keys", _P), ("n_keys", _N), ("x0_rows", _P), ("x_lo", _D), ("x_hi", _D),
        ("coef", _P), ("elem_dofs", _P), ("row_of", _P), ("T", _P), ("n_rail", _N),
        ("flex_scale", _D), ("Y", _P),
        ("u", _P), ("v", _P), ("a", _P), ("bed", _P), ("load", _P),
        ("fu", _P), ("fv", _P), ("fa", _P), ("fbed", _P), ("fload", _P),
        ("full_force", _P), ("w_full", _P), ("change", _P), ("pending", _I),
        ("weights", _P), ("dofs", _P), ("rows", _P), ("prev_rows", _P), ("prev_na", _N),
        ("changed", _P), ("blocks", _P), ("c_rows", _P), ("c_tdof", _P), ("c_vals", _P),
    )  # fmt: skip


class _Block(ctypes.Structure):
    """``block`` of ``driver.c``."""

    _fields_ = tuple(
        (name, _P)
        for name in (
            "x", "r", "forces", "penetration", "z", "vz", "w_rail", "iterations", "residual",
            "obs", "cars",
        )
    )  # fmt: skip


@functools.cache
def driver_kernel() -> Any:
    """``cosim_driver_block`` of ``driver.c``, built and cached like the bridge kernels; None
    (after one warning) if it cannot be built: runs then use the Python loop."""
    from bridge_solver.kernels import KernelBuildError, build_kernels

    try:
        path = build_kernels(source=SOURCE)
        lib = ctypes.CDLL(str(path))
        fn = lib.cosim_driver_block
        layout = (ctypes.c_ssize_t * 4)()
        lib.cosim_driver_layout(layout)
    except (KernelBuildError, OSError, AttributeError) as exc:
        log.warning("coupling driver kernel unavailable, using the Python loop: %s", exc)
        return None
    expected = (ctypes.sizeof(_Driver), _Driver.n_distinct.offset, ctypes.sizeof(_Block),
                ctypes.sizeof(_TrackSide))  # fmt: skip
    if tuple(layout) != expected:  # a declaration out of step with driver.c: never call it
        log.warning("coupling driver kernel: layout %s, declared %s; using the Python loop",
                    tuple(layout), expected)  # fmt: skip
        return None
    fn.argtypes = (ctypes.POINTER(_Driver), _N, ctypes.POINTER(_Block))
    fn.restype = _N
    return fn


@functools.cache
def _scipy_function(module: str, name: str) -> int:
    """Address of a BLAS / LAPACK routine of scipy's ``cython_blas`` / ``cython_lapack``
    (the library numpy and scipy use), 0 if it cannot be had (the driver's own loops then)."""
    try:
        import importlib

        capsule = importlib.import_module(f"scipy.linalg.{module}").__pyx_capi__[name]
        api = ctypes.pythonapi
        api.PyCapsule_GetName.restype = ctypes.c_char_p
        api.PyCapsule_GetName.argtypes = (ctypes.py_object,)
        api.PyCapsule_GetPointer.restype = ctypes.c_void_p
        api.PyCapsule_GetPointer.argtypes = (ctypes.py_object, ctypes.c_char_p)
        return int(api.PyCapsule_GetPointer(capsule, api.PyCapsule_GetName(capsule)) or 0)
    except (ImportError, AttributeError, KeyError, ValueError) as exc:
        log.info("scipy %s.%s not available to the driver: %s", module, name, exc)
        return 0


# --------------------------------------------------------------------------- the block


@dataclass
class StepBlock:
    """Consecutive converged steps ``first .. first + rows - 1`` (1-based like results.h5:
    step k ends at ``times[k - first]``) with everything an observer records of them."""

    first: int
    times: NDArray
    x: NDArray
    forces: NDArray
    penetration: NDArray
    z_wheel: NDArray
    v_wheel: NDArray
    w_rail: NDArray
    iterations: NDArray
    residual: NDArray
    observation: NDArray
    """(rows, 3, points): displacement, velocity, acceleration at the observation points."""
    car_acceleration: NDArray
    """(rows, n_cars, 3): centre, front and rear bogie (NaN where the vehicle has none)."""

    @property
    def rows(self) -> int:
        return int(self.times.size)

    def rows_slice(self, start: int, stop: int) -> StepBlock:
        """Rows ``start .. stop - 1`` as a block (views)."""
        s = slice(start, stop)
        return StepBlock(
            self.first + start, self.times[s], self.x[s], self.forces[s], self.penetration[s],
            self.z_wheel[s], self.v_wheel[s], self.w_rail[s], self.iterations[s],
            self.residual[s], self.observation[s], self.car_acceleration[s],
        )  # fmt: skip

    def result(self, i: int) -> StepResult:
        """Row ``i`` as the loop's per-step result."""
        return StepResult(
            self.forces[i], self.penetration[i], self.z_wheel[i], self.v_wheel[i],
            self.w_rail[i], int(self.iterations[i]), float(self.residual[i]),
        )  # fmt: skip


class RowBridge:
    """What a per-step observer may ask of the bridge at row ``i`` of a block."""

    def __init__(self, block: StepBlock, i: int) -> None:
        self._o = block.observation[i]

    def observe(self) -> tuple[NDArray, NDArray, NDArray]:
        return self._o[0], self._o[1], self._o[2]


class RowVehicle:
    """What a per-step observer may ask of the vehicle at row ``i`` of a block."""

    def __init__(self, block: StepBlock, i: int) -> None:
        self._a = block.car_acceleration[i]

    def car_accelerations(self) -> NDArray:
        return self._a.copy()


# --------------------------------------------------------------------------- coverage


def unsupported_reason(plan: Any, vehicle: Any, bridge: Any, law: Any) -> str | None:
    """Why the compiled driver cannot run this coupling plan (a
    :class:`~cosim.coupling.config.CouplingPlan`), vehicle, bridge and contact law, or None
    if it can."""
    from bridge_solver.modal import ModalStepper
    from bridge_solver.tracked import TrackedStepper
    from cosim.contact.laws import Hertz, LinearPenalty
    from cosim.fmu.fmi2 import Fmi2Slave
    from cosim.mapped_vehicle import MappedForceVehicle

    if plan.scheme != "implicit":
        return f"the {plan.scheme} scheme (the driver runs the implicit one)"
    if plan.acceleration != "newton":
        return f"acceleration {plan.acceleration!r} (the driver runs newton)"
    if plan.substeps != 1:
        return "communication sub-steps"
    if getattr(vehicle, "port", None) != "force-driven":
        return "a displacement-driven vehicle port"
    if not isinstance(vehicle, MappedForceVehicle) or not isinstance(vehicle.slave, Fmi2Slave):
        return "a vehicle that is not an FMI 2 FMU (FMI 3 runs in Python)"
    slave = vehicle.slave
    if not slave.can_rollback or slave.functions.fn.get("get_state") is None:
        return "a vehicle FMU without fmi2GetFMUstate/SetFMUstate"
    if [p.role for p in slave._in.ports] != ["force"] or slave._in.n != vehicle.wheels.n:
        return "vehicle inputs other than one force per wheel"
    if type(bridge) is TrackedStepper:
        if bridge.kind != "modal":
            return "a full-order bridge with its track"
        if not bridge._lazy:
            return "the tracked stepper's compiled kernel is not available"
    elif type(bridge) is not ModalStepper:
        return "a bridge solver other than the modal stepper (full order)"
    elif not bridge.uses_kernel:
        return "the modal stepper's compiled kernels are not available"
    elif bridge._external is not None:
        return "an external load on the bridge (ambient excitation)"
    if not isinstance(law, LinearPenalty | Hertz):
        return f"the contact law {type(law).__name__}"
    if driver_kernel() is None:
        return "the driver could not be compiled (no C compiler?)"
    return None


def observers_reason(observers: Any) -> str | None:
    """Why ``observers`` need the Python loop (one without ``record_block``), or None."""
    for observer in observers:
        if not hasattr(observer, "record_block"):
            return f"observer {type(observer).__name__} sees each step of the Python loop"
    return None


def check_scheme(scheme: Any) -> str | None:
    """Why the built scheme is not what the driver computes, or None (a safety net behind
    :func:`unsupported_reason`: the measures and acceleration it reads)."""
    from cosim.coupling.accel import InterfaceNewton
    from cosim.coupling.convergence import AbsRelMeasure
    from cosim.coupling.ports import ForcePort
    from cosim.coupling.schemes import ImplicitScheme

    if not isinstance(scheme, ImplicitScheme) or not isinstance(scheme.port, ForcePort):
        return "not the implicit scheme with the force port"
    if not isinstance(scheme.acceleration, InterfaceNewton):
        return "an acceleration other than newton"
    quantities = sorted(m.quantity for m in scheme.measures)
    if quantities != ["force", "penetration"] or not all(
        type(m) is AbsRelMeasure for m in scheme.measures
    ):
        return "convergence measures other than force and penetration"
    return None


# --------------------------------------------------------------------------- the driver


def _ptr(a: NDArray) -> int:
    return a.ctypes.data


def _address(fn: Any) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


class BlockDriver:
    """The compiled driver for one run (check :func:`unsupported_reason` first).

    It owns its copies of the loop's forces and of the modal state during a block, and puts
    every side's state back (FMU clock and outputs, modal state and time) after each block,
    so the Python objects stay consistent with what ran.
    """

    name = "compiled"

    def __init__(
        self, scheme: Any, vehicle: Any, bridge: Any, interface: Any, settings: Any
    ) -> None:
        self.scheme, self.vehicle, self.bridge, self.interface = scheme, vehicle, bridge, interface
        if settings.substeps != 1:
            raise CouplingError("the compiled driver runs no communication sub-steps")
        self.kernel = driver_kernel()
        slave = vehicle.slave
        wheels = interface.wheels
        n = wheels.n
        dt = settings.dt
        self.dt = dt
        self.n = n
        port = scheme.port
        flexibility = port._linearisation_for(dt).flexibility
        keep: list[Any] = []  # every array whose address the struct holds

        def arr(a: Any, dtype: Any = float) -> int:
            b = np.ascontiguousarray(a, dtype=dtype)
            keep.append(b)
            return _ptr(b)

        d = _Driver()
        fn = slave.functions.fn
        d.component = ctypes.cast(slave.component, ctypes.c_void_p).value
        d.set_real, d.get_real, d.do_step = (
            _address(fn["set_real"]), _address(fn["get_real"]), _address(fn["do_step"])
        )  # fmt: skip
        d.get_state, d.set_state = _address(fn["get_state"]), _address(fn["set_state"])
        if vehicle._slot is None:
            vehicle._slot = slave.save_state()
        self._slot = vehicle._slot
        d.fmu_state = self._slot.handle.value
        b_in = slave._in
        d.in_vr = arr(np.ctypeslib.as_array(b_in.vr), np.uintc)
        d.in_buf = arr(np.zeros(n))
        d.in_scale = arr(b_in.scale)
        b_out = slave._out
        self._out_names = b_out.names
        self._out_scale = np.ascontiguousarray(b_out.scale, dtype=float)
        d.out_vr = arr(np.ctypeslib.as_array(b_out.vr), np.uintc)
        d.n_out = b_out.n
        self._out_buf = np.zeros(b_out.n)
        d.out_buf = _ptr(self._out_buf)
        d.out_scale = _ptr(self._out_scale)
        d.z_off = b_out.slices["displacement"].start
        d.v_off = b_out.slices["velocity"].start
        ports = [slave.mapping.ports[r] for r in vehicle._car_roles]
        self._car_roles = list(vehicle._car_roles)
        self._car_names = [name for p in ports for name in p.names]
        car_vr = [vr for p in ports for vr in p.value_references]
        car_scale = [p.scale for p in ports for _ in p.value_references]
        d.car_vr = arr(np.array(car_vr, dtype=np.uintc), np.uintc)
        d.n_car = len(car_vr)
        self._car_buf = np.zeros(max(len(car_vr), 1))
        d.car_buf = _ptr(self._car_buf)
        d.car_scale = arr(np.array(car_scale, dtype=float))
        d.check_outputs = int(slave.check_outputs)
        # wheels, law
        d.n = n
        d.delta0 = arr(np.broadcast_to(interface.delta0, (n,)))
        rails = bridge._rails
        rails.check(np.zeros(n), wheels.rails)  # raises, naming what is wrong
        from bridge_solver.tracked import TrackedStepper

        self.tracked = isinstance(bridge, TrackedStepper)
        # the tracked stepper locates the contacts on their own rails (the modal one on the
        # first rail of their line, which has the same nodes and DOFs)
        lines = wheels.rails if self.tracked else rails.rail_lines.take(wheels.rails)
        d.offsets = arr(rails.rail_offsets(lines))
        d.lo, d.hi = interface.bridge_extent
        from cosim.contact.laws import Hertz

        law = interface.law
        if isinstance(law, Hertz):
            d.law, d.hertz_g, d.stiffness = 1, float(law.G), arr(np.zeros(n))
        else:
            d.law, d.stiffness = 0, arr(np.broadcast_to(law.stiffness, (n,)))
        # coupling
        force = next(m for m in scheme.measures if m.quantity == "force")
        disp = next(m for m in scheme.measures if m.quantity != "force")
        d.max_iterations = scheme.max_iterations
        d.f_abs, d.f_rel, d.d_abs, d.d_rel = (
            force.abs_tol, force.rel_tol, disp.abs_tol, disp.rel_tol
        )  # fmt: skip
        d.linear = int(settings.extrapolation == "linear")
        start = wheels.static_loads if settings.initial_forces is None else settings.initial_forces
        self.forces = np.array(start, dtype=float)
        self.previous = np.array(start, dtype=float)
        d.forces, d.previous = _ptr(self.forces), _ptr(self.previous)
        d.step = 0
        d.dt = dt
        d.S = arr(flexibility.S)
        d.group_of = arr(flexibility.group_of, np.intp)
        d.n_groups = len(flexibility.groups)
        sizes = [g.size for g in flexibility.groups]
        d.group_start = arr(np.concatenate([[0], np.cumsum(sizes)]), np.intp)
        d.group_members = arr(np.concatenate(flexibility.groups), np.intp)
        # bridge
        if self.tracked:
            m = bridge.n_bridge
            self._track = self._track_side(bridge, n, arr)
            d.track = ctypes.addressof(self._track)
            phi_obs = bridge._obs_bridge
            self._z = np.zeros((5, m))  # unused by the tracked bridge
        else:
            m = bridge.n_modes
            d.table = bridge._table_ptr
            d.transition = _ptr(bridge._integ.transition)
            d.flex = arr(bridge._integ.flexibility)
            d.mode_shapes = _address(bridge._kernels.mode_shapes)
            d.hht_step = _address(bridge._kernels.hht_step)
            d.sqrt_flex = arr(np.sqrt(bridge._integ.flexibility))
            phi_obs = bridge._phi_obs
            self._z = np.zeros((5, m))
        d.m = m
        d.z = _ptr(self._z)
        d.phi_obs = arr(phi_obs)
        d.n_obs = phi_obs.shape[0]
        self.n_obs = int(d.n_obs)
        d.dsyrk = _scipy_function("cython_blas", "dsyrk")
        d.dgesv = _scipy_function("cython_lapack", "dgesv")
        # scratch
        for name, shape, dtype in (
            ("psi", (n, m), float), ("same", n, np.intp), ("xa", n, float),
            ("offa", n, float), ("fa", n, float), ("wa", n, float), ("active", n, np.intp),
            ("coupled", n, np.intp), ("group_coupled", max(d.n_groups, 1), np.uint8),
            ("g_rail", n * n, float), ("gc", n * n, float), ("amat", n * n, float),
            ("piv", n, np.intp), ("zsave", (4, m), float), ("znew", (3, m), float),
            ("work", 8 * n, float), ("phi_d", (n, m), float), ("g_d", n * n, float),
            ("rep", n, np.intp), ("rep_row", n, np.intp), ("f_d", n, float),
            ("ipiv", n, np.intc),
        ):  # fmt: skip
            setattr(d, name, arr(np.zeros(shape, dtype=dtype), dtype))
        squares = np.array(sizes, dtype=np.intp) ** 2
        d.lu_store = arr(np.zeros(max(int(squares.sum()), 1)))
        d.lu_offset = arr(np.concatenate([[0], np.cumsum(squares)[:-1]]), np.intp)
        d.lu_piv = arr(np.zeros(n, dtype=np.intp), np.intp)
        d.lu_tangent = arr(np.zeros(n))
        d.lu_valid = arr(np.zeros(max(d.n_groups, 1), dtype=np.uint8), np.uint8)
        self._keep = keep
        self._d = d
        self.n_cars = vehicle.n_cars

    def _track_side(self, bridge: Any, n: int, arr: Any) -> _TrackSide:
        """The tracked stepper's kernels, tables and state for ``driver.c`` (``track_side``);
        its state arrays (``u``, ``v``, ``a``, ``bed``, ``load`` and their full-step pairs)
        are kept in ``self._track_state`` by address."""
        hht = bridge._hht
        kernel, rails = hht._kernel, bridge._rails
        t = _TrackSide()
        t.table = hht._table_ptr
        t.step, t.correct, t.flexibility = (
            _address(kernel.step), _address(kernel.correct), _address(kernel.flexibility)
        )  # fmt: skip
        n_dof = bridge.n_dof
        t.n_dof, t.nb, t.n_bed = n_dof, bridge.n_bridge, bridge.track.bed_dof.size
        t.alpha = hht.params.alpha
        keys, x0_rows, t.x_lo, t.x_hi = rails.search_table
        t.keys, t.n_keys, t.x0_rows = arr(keys), keys.size, arr(x0_rows)
        t.coef = arr(rails.local_power_coefficients)
        t.elem_dofs = arr(rails._elem_dofs, np.intp)
        t.row_of = arr(hht._row, np.intp)
        t.T, t.n_rail, t.flex_scale = arr(hht._T), hht._T.shape[0], hht._flex_scale
        t.Y = arr(hht._Y)
        self._track_state: dict[int, NDArray] = {}
        for name, size in (("u", n_dof), ("v", n_dof), ("a", n_dof), ("load", n_dof),
                           ("bed", 3 * t.n_bed)):  # fmt: skip
            for prefix in ("", "f"):
                a = np.zeros(size)
                self._track_state[_ptr(a)] = a
                setattr(t, prefix + name, _ptr(a))
        for name, shape, dtype in (
            ("full_force", n, float), ("w_full", n, float), ("change", n, float),
            ("weights", (n, 4), float), ("dofs", (n, 4), np.intp), ("rows", (n, 4), np.intp),
            ("prev_rows", (n, 4), np.intp), ("changed", n, np.uint8),
            ("blocks", n * n * 16, float), ("c_rows", 4 * n, np.intp),
            ("c_tdof", 4 * n, np.intp), ("c_vals", 4 * n, float),
        ):  # fmt: skip
            setattr(t, name, arr(np.zeros(shape, dtype=dtype), dtype))
        t.prev_na = -1
        return t

    def _track_in(self) -> None:
        """The tracked stepper's state at t_n into the driver's arrays."""
        bridge, t = self.bridge, self._track
        bridge._materialize()
        for name, value in (("u", bridge._u), ("v", bridge._v), ("a", bridge._a),
                            ("load", bridge._load), ("bed", bridge._bed_state)):  # fmt: skip
            self._track_state[getattr(t, name)][:] = np.ravel(value)

    def _track_out(self) -> None:
        """The driver's state back into the tracked stepper (no lazy step pending)."""
        bridge, t = self.bridge, self._track
        state = {name: self._track_state[getattr(t, name)].copy()
                 for name in ("u", "v", "a", "load", "bed")}  # fmt: skip
        bridge._u, bridge._v, bridge._a = state["u"], state["v"], state["a"]
        bridge._load = state["load"]
        bridge._bed_state = state["bed"].reshape(3, -1)
        bridge._full = bridge._pending = bridge._snap = bridge._cache = None

    def advance(
        self, first: int, xs: NDArray, rs: NDArray
    ) -> tuple[StepBlock, BaseException | None]:
        """Steps ``first .. first + len(xs) - 1`` (0-based); the converged ones as a block
        and the error that stopped the block early, if any (raised by the caller after the
        observers have seen the steps before it)."""
        d, slave, bridge = self._d, self.vehicle.slave, self.bridge
        rows, n = xs.shape
        xs = np.ascontiguousarray(xs, dtype=float)
        rs = np.ascontiguousarray(rs, dtype=float)
        out = {
            key: np.zeros((rows, n))
            for key in ("forces", "penetration", "z", "vz", "w_rail")
        }
        iterations = np.zeros(rows, dtype=np.intc)
        residual = np.zeros(rows)
        obs = np.zeros((rows, 3, self.n_obs))
        cars = np.zeros((rows, max(int(d.n_car), 1)))
        blk = _Block(
            _ptr(xs), _ptr(rs), _ptr(out["forces"]), _ptr(out["penetration"]), _ptr(out["z"]),
            _ptr(out["vz"]), _ptr(out["w_rail"]), _ptr(iterations), _ptr(residual),
            _ptr(obs), _ptr(cars),
        )  # fmt: skip
        # both sides' state in: the FMU clock as base + n dt, the modal state
        c = slave._clock
        if c.step != self.dt:
            c.base, c.step, c.n = c.time, self.dt, 0
        d.clock_base, d.clock_step, d.clock_n = c.base, c.step, c.n
        d.fmu_state = self._slot.handle.value
        if self.tracked:
            self._track_in()
        else:
            self._z[:4] = bridge._z[:4]
        d.bridge_time = bridge.time
        d.step = first
        slave.messages.clear()
        done = int(self.kernel(ctypes.byref(d), rows, ctypes.byref(blk)))
        # ... and out again
        self._slot.handle.value = d.fmu_state
        if self.tracked:
            self._track_out()
        else:
            bridge._z[:4] = self._z[:4]
            bridge._located = None
        bridge.time = d.bridge_time
        error = None if done == rows else self._error(first + done)
        c.n = d.clock_n
        if done:
            values = self._out_buf * self._out_scale
            values.flags.writeable = False
            self.vehicle._values = values
        times = np.arange(first, first + rows) * self.dt + self.dt  # the loop's step * dt + dt
        block = StepBlock(
            first + 1, times, xs, out["forces"], out["penetration"], out["z"], out["vz"],
            out["w_rail"], iterations.astype(np.int64), residual, obs, self._cars(cars),
        ).rows_slice(0, done)  # fmt: skip
        return block, error

    def _cars(self, raw: NDArray) -> NDArray:
        """(rows, n_cars, 3) from the car outputs read, NaN where the vehicle has none."""
        rows = raw.shape[0]
        acc = np.full((rows, self.n_cars, 3), np.nan)
        if self._car_roles:
            values = raw[:, : len(self._car_roles) * self.n_cars].reshape(
                rows, len(self._car_roles), self.n_cars
            )
            for k, role in enumerate(self._car_roles):
                acc[:, :, ("az", "az_front", "az_rear").index(role)] = values[:, k]
        return acc

    def _error(self, step: int) -> BaseException:
        """The error the Python path raises for the driver's report at 0-based ``step``."""
        d, slave = self._d, self.vehicle.slave
        time = step * self.dt
        code = d.err
        if code == _NOT_CONVERGED:
            return ConvergenceError(
                step + 1, time + self.dt, int(d.max_iterations), int(d.err_index), d.err_norm
            )
        if code == _NON_FINITE:
            return CouplingError(
                f"non-finite wheel or rail displacement at t = {time + self.dt:.6f} s, "
                f"wheel {int(d.err_index) + 1}"
            )
        if code == _SINGULAR:
            return np.linalg.LinAlgError("Singular matrix")
        if code == _BRIDGE:
            from bridge_solver.errors import LoadError

            return LoadError("contacts: positions x and forces must be finite")
        from cosim.fmu.base import FmuOutputError

        c = slave._clock
        if code in (_FMU_OUTPUT, _CAR_OUTPUT):
            # after the step, as the Python path reads them (the driver counts a converged
            # step before it reads the car outputs)
            c.n = d.clock_n + (1 if code == _FMU_OUTPUT else 0)
            names = self._out_names if code == _FMU_OUTPUT else self._car_names
            return FmuOutputError(
                f"{slave.path}: output {names[int(d.err_index)]!r} = {d.err_value} "
                f"at t = {slave.time:.6g} s is not finite"
            )
        role = _CALLS[int(d.err_call)]
        if d.err_call == 2:  # the wheel outputs, read after the step
            c.n = d.clock_n + 1
        name = slave.functions.name[role]
        if role == "do_step":
            c.n = d.clock_n
            name = f"{name} at t = {slave.time:.6g} s"
        try:
            slave._check(int(d.err_status), name)
        except Exception as exc:  # FmuCallError with the FMU's own messages
            return exc
        return CouplingError(f"{name} failed with status {int(d.err_status)}")
