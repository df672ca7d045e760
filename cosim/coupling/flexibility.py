"""The interface flexibility of one step and the Newton solves with it, exploiting structure.

``G = S + G_rail``: ``S`` is the vehicle's step compliance (constant for a linear vehicle,
block-diagonal over groups of wheels that share a body, i.e. cars), ``G_rail`` the bridge's
contact flexibility among the wheels on the bridge this step. Newton needs
``(I + diag(t) G)^-1 r``: only the groups with a wheel on the bridge are coupled through the
bridge and need one dense solve; every other group is an independent small system, solved
all at once as a batch with inverses kept while the tangents of its wheels stay the same.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components


class DenseFlexibility:
    """A plain dense ``G`` (for small problems and tests)."""

    def __init__(self, G: NDArray) -> None:
        self.G = G

    def matvec(self, x: NDArray) -> NDArray:
        return self.G @ x

    def solve(self, tangent: NDArray, rhs: NDArray) -> NDArray:
        A = tangent[:, None] * self.G
        A[np.diag_indices_from(A)] += 1.0
        return np.linalg.solve(A, rhs)


class InterfaceFlexibility:
    """``S`` (fixed) plus the bridge's flexibility on the active wheels (set every step)."""

    def __init__(self, compliance: NDArray) -> None:
        self.S = np.asarray(compliance, dtype=float)
        n_groups, label = connected_components(csr_matrix(self.S != 0.0), directed=False)
        self.group_of = label
        self.groups = [np.flatnonzero(label == g) for g in range(n_groups)]
        self._uniform = len({g.size for g in self.groups}) == 1
        if self._uniform:
            idx = np.stack(self.groups)
            self._blocks = self.S[idx[:, :, None], idx[:, None, :]]
        self.active = np.zeros(0, dtype=np.int64)
        self.g_rail = np.zeros((0, 0))
        self._key: bytes | None = None
        self._active_key: bytes | None = None
        self._free_key: bytes | None = None
        self._set_coupling(self.active)

    def set_step(self, active: NDArray, g_rail: NDArray) -> None:
        """The wheels on the bridge this step and the bridge's flexibility among them."""
        self.active = active
        self.g_rail = g_rail
        self._set_coupling(active)

    def _set_coupling(self, active: NDArray) -> None:
        active_key = active.tobytes()
        if active_key != self._active_key:
            # The wheels on the bridge change only every few steps: the coupled groups and
            # where the active wheels sit among them are kept until they do.
            self._active_key = active_key
            self._set_groups(active)
        if self._c.size:
            self._Gc = self._Sc.copy()
            self._Gc.reshape(-1)[self._active_flat] += self.g_rail.ravel()

    def _set_groups(self, active: NDArray) -> None:
        coupled = np.unique(self.group_of[active]) if active.size else np.zeros(0, np.int64)
        key = coupled.tobytes()
        if key != self._key:
            # Which groups the bridge couples changes only when a car enters or leaves it.
            self._key = key
            self._c = (
                np.sort(np.concatenate([self.groups[g] for g in coupled]))
                if coupled.size
                else np.zeros(0, np.int64)
            )
            self._Sc = self.S[np.ix_(self._c, self._c)]
            self._free_groups = np.setdiff1d(np.arange(len(self.groups)), coupled)
            if self._uniform and self._free_groups.size:
                self._free_idx = np.stack([self.groups[g] for g in self._free_groups])
                self._free_blocks = self._blocks[self._free_groups]
                self._free_eye = np.eye(self._free_idx.shape[1])
            self._free_key = None
        if self._c.size:
            # flat indices of the (active, active) entries of the coupled block
            pos = np.searchsorted(self._c, active)
            self._active_flat = (pos[:, None] * self._c.size + pos[None, :]).ravel()

    def matvec(self, x: NDArray) -> NDArray:
        y = self.S @ x
        if self.active.size:
            y[self.active] += self.g_rail @ x[self.active]
        return y

    def solve(self, tangent: NDArray, rhs: NDArray) -> NDArray:
        """``(I + diag(tangent) G)^-1 rhs``."""
        out = np.empty_like(rhs)
        c = self._c
        if c.size:
            A = tangent[c, None] * self._Gc
            A.reshape(-1)[:: c.size + 1] += 1.0  # the diagonal (A is a new C-ordered array)
            # LAPACK gesv directly: the same solve as numpy.linalg.solve without its wrapper
            _, _, x, info = lapack.dgesv(A, rhs[c], overwrite_b=1)
            if info > 0:
                raise np.linalg.LinAlgError("Singular matrix")
            out[c] = x
        free = self._free_groups
        if free.size:
            if self._uniform:
                idx = self._free_idx
                t_free = tangent[idx]
                key = t_free.tobytes()
                if key != self._free_key:
                    # Off the bridge a group's matrix changes only with its wheels' tangents,
                    # which a linear law keeps while the contacts stay closed: invert the
                    # batch once and apply it until then.
                    A = t_free[:, :, None] * self._free_blocks
                    A += self._free_eye
                    self._free_inv = np.linalg.inv(A)
                    self._free_key = key
                out[idx] = np.einsum("gij,gj->gi", self._free_inv, rhs[idx])
            else:
                for g in free:
                    i = self.groups[g]
                    A = tangent[i, None] * self.S[np.ix_(i, i)]
                    A[np.diag_indices_from(A)] += 1.0
                    out[i] = np.linalg.solve(A, rhs[i])
        return out
