"""IQN-ILS: interface quasi-Newton with an inverse Jacobian from least squares.

Degroote, Bathe & Vierendeels (2009), Computers & Structures 87: 793-801. With residual
``r = h - x``, the columns ``V = [r_k - r_{k-1}, ...]`` and ``W = [h_k - h_{k-1}, ...]``, the
next input is ``x = h_k + W c`` where ``c`` minimises ``|V c + r_k|``. Columns of ``reuse``
past steps may be kept.

Filter. The least-squares problem keeps only columns that bring new directions: the QR2
filter of Haelterman et al. (2016), Computers & Structures 171: 9-17, as preCICE implements
it (``src/acceleration/impl/QRFactorization.cpp``): columns are orthogonalised newest first
and one is dropped when the part of it orthogonal to the kept ones is below ``filter_eps``
times its own norm. preCICE's documentation (configuration-acceleration) recommends QR2,
starting from a limit of 1e-2 or 1e-3, and finds the filter insensitive to it. The default
here, 1e-4, converged every run of benchmarks/study_iqn_ils.py with as few iterations as 1e-3
and 1e-2 (within 0.2 %) or fewer (up to 14 %; docs/coupling-stability.md, IQN-ILS).

The earlier filter (QR1 against the whole ``R``, 1e-10) kept columns up to a condition number
of about 1e10: near convergence the least-squares solution then fitted the evaluations'
round-off (1e-10 N on 6e4 N forces) with large, nearly cancelling combinations of the first
iterations' columns (1e4-1e5 N, some from iterates where a contact had opened), the update
carried 1e-3-1e-2 N of noise, above the force tolerance, and the step stalled (issue 13).

First iteration. Before any secant exists the update is an under-relaxed fixed-point step
``x + omega r``. With a stiff contact on a flexible rail the loop gain ``rho(dh/dF)`` reaches
5-6 (slab and ballasted track, dt = 2 ms), where ``omega = 0.5`` multiplies the error by
``|1 - omega (1 + gain)|`` = 2-2.6 and the second iterate lifts wheels off the rail (the
secants then mix two branches of the contact law; such steps stopped those runs); 0.1
(preCICE's "robust choice" of initial relaxation) contracts it for a gain up to 19.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from cosim.coupling.ports import Linearisation

DEFAULT_RELAXATION = 0.1
"""Under-relaxation of each step's first iteration (preCICE: "0.1 is a robust choice")."""

DEFAULT_FILTER = 1e-4
"""QR2 filter limit (preCICE starts from 1e-3 or 1e-2; 1e-4 measured as robust, see above)."""

FAILURE_HINT = (
    "IQN-ILS (secants, no linearisation) did not resolve this step: use coupling.acceleration"
    " = 'newton' (the exact linearisation) or a smaller integrator.dt"
    " (docs/coupling-stability.md, IQN-ILS)"
)
"""What a run stopped by a non-converged IQN-ILS step says to do (one clause)."""


def qr2_columns(V: NDArray, eps: float) -> NDArray:
    """Indices of the columns of ``V`` (newest first) that the QR2 filter keeps.

    Each column is orthogonalised against the kept newer ones (classical Gram-Schmidt, once
    repeated, which makes it orthogonal to working precision); it is kept when the remaining
    part is at least ``eps`` times its norm. At most as many columns as rows are kept.
    """
    rows = V.shape[0]
    basis = np.zeros((rows, 0))
    keep: list[int] = []
    for j in range(V.shape[1]):
        if len(keep) == rows:
            break
        v = V[:, j].copy()
        norm = float(np.linalg.norm(v))
        if norm == 0.0:
            continue
        for _ in range(2):
            v -= basis @ (basis.T @ v)
        rest = float(np.linalg.norm(v))
        if rest <= eps * norm or rest == 0.0:
            continue
        basis = np.column_stack([basis, v / rest])
        keep.append(j)
    return np.array(keep, dtype=int)


def filtered_least_squares(V: NDArray, r: NDArray, eps: float) -> tuple[NDArray, NDArray]:
    """Solve ``min |V c + r|`` over the columns the QR2 filter keeps; returns (c, kept)."""
    keep = qr2_columns(V, eps)
    if keep.size == 0:
        return np.zeros(0), keep
    Q, R = np.linalg.qr(V[:, keep])
    return np.linalg.solve(R, -(Q.T @ r)), keep


class IQNILSAcceleration:
    """Quasi-Newton on the contact forces, built from this (and past) steps' iterates."""

    needs_linearisation = False

    def __init__(
        self,
        omega: float = DEFAULT_RELAXATION,
        reuse: int = 0,
        filter_eps: float = DEFAULT_FILTER,
    ) -> None:
        if not 0.0 < omega <= 1.0:
            raise ValueError(f"coupling.iqn_relaxation = {omega}: must be in (0, 1]")
        if reuse < 0:
            raise ValueError(f"coupling.iqn_reuse = {reuse}: must be >= 0")
        if not 0.0 <= filter_eps < 1.0:
            raise ValueError(f"coupling.iqn_filter = {filter_eps}: must be in [0, 1)")
        self.omega = omega
        self.filter_eps = filter_eps
        self.reuse = reuse
        self._past: deque[tuple[NDArray, NDArray]] = (
            deque(maxlen=reuse) if reuse else deque(maxlen=0)
        )
        self._dV: list[NDArray] = []
        self._dW: list[NDArray] = []
        self._last: tuple[NDArray, NDArray] | None = None

    @property
    def failure_hint(self) -> str:
        """What a run stopped by a step this acceleration did not resolve should say to do."""
        if not self.reuse:
            return FAILURE_HINT
        return FAILURE_HINT + (
            f"; coupling.iqn_reuse = {self.reuse} keeps secants of past steps, made at other"
            " wheel positions and contacts: set it to 0"
        )

    def update(self, x: NDArray, h: NDArray, linearisation: Linearisation | None = None) -> NDArray:
        r = h - x
        if self._last is not None:
            r_old, h_old = self._last
            self._dV.insert(0, r - r_old)
            self._dW.insert(0, h - h_old)
        self._last = (r, h)
        V, W = self._columns()
        if V is None:
            return x + self.omega * r
        c, keep = filtered_least_squares(V, r, self.filter_eps)
        if keep.size == 0:
            return x + self.omega * r
        return h + W[:, keep] @ c

    def _columns(self) -> tuple[NDArray | None, NDArray | None]:
        blocks_v = list(self._dV)
        blocks_w = list(self._dW)
        for v_cols, w_cols in self._past:
            if v_cols.shape[0] == (blocks_v[0].shape[0] if blocks_v else v_cols.shape[0]):
                blocks_v.extend(v_cols.T)
                blocks_w.extend(w_cols.T)
        if not blocks_v:
            return None, None
        return np.column_stack(blocks_v), np.column_stack(blocks_w)

    def window_done(self) -> None:
        if self._past.maxlen and self._dV:
            self._past.appendleft((np.column_stack(self._dV), np.column_stack(self._dW)))
        self._dV, self._dW, self._last = [], [], None
