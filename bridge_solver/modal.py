"""Modal bridge stepper: mass-normalised modes, modal damping, each mode an HHT-alpha SDOF.

With u = Phi q (Phi^T M Phi = I, Phi^T K Phi = diag(omega^2)) and modal damping
2 zeta_i omega_i, each mode obeys q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = phi_i^T N^T f,
integrated with the same HHT-alpha scheme as the full-order model (:class:`DiagonalHHT`).

Cost per step grows with modes x contacts, not with the mesh: the mode shapes are tabulated at
the rail slots (w and slope of each rail node), and each contact keeps a private (4, n_modes)
copy of its element's rows, refreshed only when it enters another element. The modal load is
then one dense product of the (4 n_contacts) weighted forces with those rows, and the rail
response one product of the rows with (q, q', q'').

Modes missing from the basis are missing from the response (no static correction): keep modes
to well above the loading frequencies (the reference notes ask for 80-100 Hz) and check the
convergence (docs/bridge-time-integration.md).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.sparse import linalg as spla

from bridge_solver.damping import modal_damping_ratios
from bridge_solver.eigen import shift_invert_operator
from bridge_solver.errors import EigenError, IntegratorError, LoadError
from bridge_solver.hht import DiagonalHHT, HHTParameters
from bridge_solver.loads import ContactInterpolation, RailInterpolator
from bridge_solver.model import BridgeModel

__all__ = ["ModalBasis", "ModalState", "ModalStepper", "compute_modes"]

log = logging.getLogger(__name__)

DENSE_LIMIT = 1500
"""Models with at most this many DOFs are solved densely when many modes are wanted."""


@dataclass(frozen=True)
class ModalBasis:
    """Mass-normalised modes: ``omega`` (m,) rad/s ascending, ``phi`` (n_dof, m)."""

    omega: NDArray[np.float64]
    phi: NDArray[np.float64]

    @property
    def frequencies_hz(self) -> NDArray[np.float64]:
        """Natural frequencies, Hz."""
        return self.omega / (2.0 * math.pi)

    def truncated(self, n_modes: int) -> ModalBasis:
        """The first ``n_modes`` modes."""
        return ModalBasis(self.omega[:n_modes], self.phi[:, :n_modes])


def _eig(model: BridgeModel, k: int) -> tuple[NDArray, NDArray]:
    n = model.n_dof
    if k >= n - 1 or (n <= DENSE_LIMIT and k > n // 4):
        K, M = model.K.toarray(), model.M.toarray()
        lam, phi = scipy.linalg.eigh(K, M, subset_by_index=(0, k - 1))
    else:
        # K itself is factorised (sigma = 0): positive definite for a model without mechanisms.
        # SuperLU only (not CHOLMOD even when importable), so a basis, and the mode cache
        # holding it, does not depend on what happens to be installed.
        opinv, _ = shift_invert_operator(model.K, model.M, 0.0, use_cholmod=False)
        lam, phi = spla.eigsh(
            model.K.tocsc(), k=k, M=model.M.tocsc(), sigma=0.0, which="LM", OPinv=opinv
        )
    order = np.argsort(lam)
    return lam[order], phi[:, order]


def compute_modes(
    model: BridgeModel, *, max_modes: int | None = None, cutoff_hz: float | None = None
) -> ModalBasis:
    """The lowest modes of ``model``: all up to ``cutoff_hz`` and/or at most ``max_modes``.

    Shift-invert Lanczos about 0 (``scipy.sparse.linalg.eigsh`` on SuperLU's symmetric-mode
    factor of K, :func:`bridge_solver.eigen.shift_invert_operator`), dense for small models; with a
    cut-off the number requested doubles until a mode above it is found.
    """
    n = model.n_dof
    if max_modes is None and cutoff_hz is None:
        msg = "compute_modes: give max_modes and/or cutoff_hz"
        raise IntegratorError(msg)
    if max_modes is not None and not (isinstance(max_modes, int) and 1 <= max_modes <= n):
        msg = f"max_modes = {max_modes!r}, must be an integer in [1, {n}] (the model's DOFs)"
        raise IntegratorError(msg)
    if cutoff_hz is not None and not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
        msg = f"cutoff_hz = {cutoff_hz!r}, must be finite and > 0"
        raise IntegratorError(msg)
    limit = n if max_modes is None else max_modes
    k = limit if cutoff_hz is None else min(limit, 20)
    while True:
        try:
            lam, phi = _eig(model, k)
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            msg = f"model {model.name!r}: eigen solution for {k} modes failed: {exc}"
            raise EigenError(msg) from None
        target = (2.0 * math.pi * cutoff_hz) ** 2 if cutoff_hz is not None else 0.0
        if cutoff_hz is None or k >= limit or lam[-1] > target:
            break
        # Mode count grows about linearly with frequency for beam and plate-like structures
        # (N ~ f^(1/2) for a beam, ~ f for a plate): extrapolate, with a margin, rather than
        # double, so a cut-off well above the first solve costs two solves, not five.
        f_ratio = math.sqrt(target / lam[-1])
        k = min(max(2 * k, math.ceil(1.25 * k * f_ratio) + 10), limit)
    if np.any(lam <= 0):
        msg = f"model {model.name!r}: {int(np.sum(lam <= 0))} mode(s) with omega^2 <= 0 (mechanism)"
        raise EigenError(msg)
    omega = np.sqrt(lam)
    if cutoff_hz is not None:
        keep = omega <= 2.0 * math.pi * cutoff_hz
        omega, phi = omega[keep], phi[:, keep]
        if omega.size == 0:
            msg = f"model {model.name!r}: no mode below cutoff_hz = {cutoff_hz}"
            raise EigenError(msg)
    # normalise to unit modal mass (eigsh/eigh already do; this guards round-off)
    mass = np.einsum("ij,ij->j", phi, model.M @ phi)
    phi = phi / np.sqrt(mass)
    log.info(
        "model %r: %d modes, %.3g .. %.3g Hz",
        model.name,
        omega.size,
        omega[0] / (2 * math.pi),
        omega[-1] / (2 * math.pi),
    )
    return ModalBasis(omega, np.ascontiguousarray(phi))


def _same(cached: NDArray, cached_bytes: bytes, new: NDArray) -> bool:
    """``new`` holds the same values as ``cached`` (whose bytes are ``cached_bytes``).

    An array of the cached dtype and shape is compared by its bytes; anything else counts as
    different (the caller then recomputes, which is always correct).
    """
    return (
        type(new) is np.ndarray
        and new.dtype == cached.dtype
        and new.shape == cached.shape
        and new.tobytes() == cached_bytes
    )


class ModalState(NamedTuple):
    """Snapshot of a :class:`ModalStepper` (private copies)."""

    time: float
    state: NDArray[np.float64]
    load: NDArray[np.float64]


class ModalStepper:
    """HHT-alpha on the modal model; starts at rest in the dead-load equilibrium.

    Args:
        model: the assembled bridge.
        dt: time step, s.
        alpha: HHT alpha in [-1/3, 0].
        max_modes: keep at most this many modes.
        cutoff_hz: keep the modes up to this frequency.
        damping_ratio: ratio for every mode (scalar) or per mode; default ``model.damping_ratio``.
        basis: precomputed modes (then ``max_modes``/``cutoff_hz`` only truncate it).
        time: initial time, s.
    """

    def __init__(
        self,
        model: BridgeModel,
        dt: float,
        alpha: float,
        *,
        max_modes: int | None = None,
        cutoff_hz: float | None = None,
        damping_ratio: float | NDArray[np.float64] | None = None,
        basis: ModalBasis | None = None,
        time: float = 0.0,
    ) -> None:
        self.model = model
        self.params = HHTParameters(alpha)
        if basis is None:
            basis = compute_modes(model, max_modes=max_modes, cutoff_hz=cutoff_hz)
        else:
            if basis.phi.shape[0] != model.n_dof:
                msg = f"basis has {basis.phi.shape[0]} DOFs, model {model.name!r} {model.n_dof}"
                raise IntegratorError(msg)
            keep = basis.omega.size
            if cutoff_hz is not None:
                keep = int(np.sum(basis.omega <= 2.0 * math.pi * cutoff_hz))
            if max_modes is not None:
                keep = min(keep, max_modes)
            basis = basis.truncated(keep)
        self.basis = basis
        m = basis.omega.size
        zeta = model.damping_ratio if damping_ratio is None else damping_ratio
        self.zeta = modal_damping_ratios(zeta, m)
        self._integ = DiagonalHHT(self.params, dt, basis.omega, self.zeta)
        self.dt = self._integ.dt
        self.time = float(time)
        self._rails = RailInterpolator(model.rails, model.n_dof)
        # Mode-shape rows at the rail slots, grouped per element: block i = slots 2i .. 2i+3.
        # Contacts outside a rail point at a node that starts no element (zero weights) or at
        # -1: pad so that every such block exists.
        rows = np.vstack([basis.phi[self._rails.slot_dof], np.zeros((4, m))])
        first = 2 * np.arange(self._rails.node_x.size + 1)
        self._blocks = np.ascontiguousarray(np.stack([rows[first + k] for k in range(4)], axis=1))
        obs = np.array([p.w_dof for p in model.observation_points], dtype=np.int64)
        self._phi_obs = np.where((obs >= 0)[:, None], basis.phi[np.maximum(obs, 0)], 0.0)
        self._state = np.zeros((3, m))
        self._load = np.zeros(m)
        self._psi_cache: tuple | None = None
        self._rows_node: NDArray[np.int64] | None = None
        self._rows = np.zeros((0, 4, m))
        log.info(
            "modal stepper for %r: %d modes to %.4g Hz, dt = %g s, alpha = %g",
            model.name,
            m,
            basis.omega[-1] / (2 * math.pi),
            self.dt,
            alpha,
        )

    @property
    def n_modes(self) -> int:
        """Number of modes kept."""
        return int(self.basis.omega.size)

    # ------------------------------------------------------------------ contacts
    def _contacts(self, x: NDArray, rail: NDArray) -> tuple[ContactInterpolation, NDArray]:
        """Weights and the (n, 4, m) mode rows of the contacts' elements (cached per contact).

        ``x``, ``rail`` must have passed ``RailInterpolator.check``.
        """
        where = self._rails.locate_checked(x, rail)
        node = where.node
        if self._rows_node is None or self._rows_node.shape != node.shape:
            self._rows = self._blocks.take(node, axis=0)
            self._rows_node = node.copy()
        else:
            changed = node != self._rows_node
            if changed.any():
                self._rows[changed] = self._blocks[node[changed]]
                self._rows_node[changed] = node[changed]
        return where, self._rows

    def _psi(self, x: NDArray, rail: NDArray) -> NDArray[np.float64]:
        """``psi = N Phi`` (n, m): mode shapes at the contacts, kept while they stay put.

        Within a coupled step the master asks for loads, responses and the flexibility at the
        same positions several times; computing psi once per position set makes each of
        those a single small product. The positions are compared by their bytes (a few
        hundred bytes: far cheaper than ``np.array_equal``); anything else is a cache miss
        and goes through the full check.
        """
        c = self._psi_cache
        if c is not None:
            if x is c[5] and rail is c[6]:
                # the caller's arrays of the last miss (the master passes the same ones all
                # step): only their contents can have changed
                if x.shape == c[0].shape and x.tobytes() == c[1] and rail.tobytes() == c[3]:
                    return c[4]
            elif _same(c[0], c[1], x) and _same(c[2], c[3], rail):
                return c[4]
        x_in, rail_in = x, rail
        x, rail = self._rails.check(x, rail)
        where, rows = self._contacts(x, rail)
        psi = np.einsum("ckm,ck->cm", rows, where.weights)
        x, rail = x.copy(), rail.copy()
        x_bytes, rail_bytes = x.tobytes(), rail.tobytes()
        same_in = _same(x, x_bytes, x_in) and _same(rail, rail_bytes, rail_in)
        self._psi_cache = (
            x, x_bytes, rail, rail_bytes, psi, *((x_in, rail_in) if same_in else (None, None))
        )
        return psi

    def mode_shapes(self, x: NDArray, rail: NDArray) -> NDArray[np.float64]:
        """Mode shapes at the contacts ``(x, rail)``: ``N Phi`` (n_contacts, n_modes)."""
        return self._psi(np.asarray(x, dtype=float), np.asarray(rail)).copy()

    def modal_load(self, x: NDArray, rail: NDArray, force: NDArray) -> NDArray[np.float64]:
        """Modal forces Phi^T N^T f (m,) of ``force`` at ``(x, rail)``."""
        psi = self._psi(x, rail)
        f = np.asarray(force, dtype=float)
        if f.shape != (psi.shape[0],):
            msg = f"contacts: force {f.shape} must have the shape of x ({psi.shape[0]},)"
            raise LoadError(msg)
        if not math.isfinite(float(np.add.reduce(f))):
            raise LoadError("contacts: positions x and forces must be finite")
        return f @ psi

    # ------------------------------------------------------------------ BridgeStepper
    def step(self, x: NDArray, rail: NDArray, force: NDArray) -> None:
        """Advance to ``time + dt`` with ``force`` at ``(x, rail)`` at the end of the step."""
        load = self.modal_load(x, rail, force)
        self._state = self._integ.step(self._state, self._load, load)
        self._load = load
        self.time += self.dt

    def rail_response(self, x: NDArray, rail: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Vertical displacement, velocity, acceleration of the rail at ``(x, rail)`` now."""
        vals = self._psi(x, rail) @ self._state.T
        return vals[:, 0], vals[:, 1], vals[:, 2]

    def observe(self) -> tuple[NDArray, NDArray, NDArray]:
        """Vertical displacement, velocity, acceleration at the observation points now."""
        vals = self._phi_obs @ self._state.T
        return vals[:, 0], vals[:, 1], vals[:, 2]

    def contact_flexibility(self, x: NDArray, rail: NDArray) -> NDArray:
        """G = psi diag((1+alpha) beta dt^2 / s_i) psi^T, psi = N Phi at ``(x, rail)``."""
        psi = self._psi(x, rail)
        return (psi * self._integ.flexibility) @ psi.T

    def save_state(self) -> ModalState:
        """Snapshot of time, (q, q', q'') and the modal load of t_n."""
        return ModalState(self.time, self._state.copy(), self._load.copy())

    def restore_state(self, state: ModalState) -> None:
        """Return to ``state`` (taken by :meth:`save_state`)."""
        self.time = state.time
        self._state = state.state.copy()
        self._load = state.load.copy()

    # ------------------------------------------------------------------ extras
    def start_static(self, x: NDArray, rail: NDArray, force: NDArray) -> None:
        """Start from the static deflection of the modal model under the standing loads.

        q0 = p / omega^2, q0' = 0, q0'' = p - omega^2 q0 = 0; the loads become those of t_n.
        """
        load = self.modal_load(x, rail, force)
        self._state = np.zeros_like(self._state)
        self._state[0] = load / self.basis.omega**2
        self._load = load

    def dof_response(self) -> tuple[NDArray, NDArray, NDArray]:
        """u, v, a on all free DOFs now (Phi q, Phi q', Phi q'')."""
        vals = self.basis.phi @ self._state.T
        return vals[:, 0], vals[:, 1], vals[:, 2]
