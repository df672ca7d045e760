"""Vertical point loads on the rails: where a contact sits and how it maps to the model's DOFs.

A contact at position x on rail r lies in the rail element [x_i, x_{i+1}] (h = x_{i+1} - x_i,
xi = (x - x_i)/h). Along the element the rail's vertical displacement is the cubic Hermite
interpolation of the nodal values w and slopes w' (the beam element's own shape functions):

    w(x) = H1 w_i + h H2 w'_i + H3 w_{i+1} + h H4 w'_{i+1}
    H1 = 1 - 3 xi^2 + 2 xi^3,  H2 = xi - 2 xi^2 + xi^3,  H3 = 3 xi^2 - 2 xi^3,  H4 = xi^3 - xi^2

with w'_i = slope_sign * (value of slope_dof[i]). Collecting the weights per contact gives the
interpolation matrix N (n_contacts x n_dof): rail displacement = N u, and by virtual work the
consistent nodal load of contact forces f is N^T f. A contact outside its rail's nodes gets a
zero row (rigid ground beyond the model). Fixed DOFs (-1) get zero weight.

Each rail node owns two *slots* (w, slope); the slots of the nodes of one element are
contiguous (2 i .. 2 i + 3), so a contact is described by its element's first node i and four
weights. Both steppers use that: the full-order one maps slots to DOFs, the modal one to rows of
a table of mode shapes at the rail slots.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from bridge_solver.errors import LoadError
from bridge_solver.model import RailLine

__all__ = ["ContactInterpolation", "RailInterpolator", "hermite_weights"]


def hermite_weights(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 4) cubic Hermite values [H1, H2, H3, H4] at ``xi`` in [0, 1] (slope terms without h)."""
    xi = np.asarray(xi, dtype=float)
    xi2 = xi * xi
    xi3 = xi2 * xi
    h = np.empty((*xi.shape, 4))
    h[..., 2] = 3.0 * xi2 - 2.0 * xi3
    h[..., 0] = 1.0 - h[..., 2]
    h[..., 1] = xi - 2.0 * xi2 + xi3
    h[..., 3] = xi3 - xi2
    return h


class ContactInterpolation(NamedTuple):
    """Where a set of contacts sits: element first node ``node`` (global rail-node index; for a
    contact outside its rail a node that starts no element, or -1), ``weights`` (n, 4) on the
    slots 2 node .. 2 node + 3 (zero rows outside), and ``inside`` (n,) bool."""

    node: NDArray[np.int64]
    weights: NDArray[np.float64]
    inside: NDArray[np.bool_]


class RailInterpolator:
    """The model's rails concatenated into one table; locates contacts and builds N, N^T f, N u."""

    def __init__(self, rails: Sequence[RailLine], n_dof: int) -> None:
        if len(rails) == 0:
            msg = "the model has no rails: contact loads need at least one RailLine"
            raise LoadError(msg)
        self.n_dof = int(n_dof)
        self.n_rails = len(rails)
        xs, slot_dof, slot_scale, first, last = [], [], [], [], []
        start = 0
        for r, line in enumerate(rails):
            x = np.asarray(line.x, dtype=float)
            n = x.size
            w_dof = np.asarray(line.w_dof, dtype=np.int64)
            s_dof = np.asarray(line.slope_dof, dtype=np.int64)
            if n < 2 or w_dof.shape != (n,) or s_dof.shape != (n,):
                msg = (
                    f"rail {r} ({line.name!r}): x, w_dof, slope_dof must be 1-D of one length >= 2,"
                    f" got {x.shape}, {w_dof.shape}, {s_dof.shape}"
                )
                raise LoadError(msg)
            if not np.all(np.isfinite(x)) or np.any(np.diff(x) <= 0):
                msg = f"rail {r} ({line.name!r}): node positions x must be finite and increasing"
                raise LoadError(msg)
            for name, d in (("w_dof", w_dof), ("slope_dof", s_dof)):
                if np.any(d < -1) or np.any(d >= n_dof):
                    msg = f"rail {r} ({line.name!r}): {name} outside [-1, {n_dof - 1}]"
                    raise LoadError(msg)
            dof = np.stack([w_dof, s_dof], axis=1)
            scale = np.stack([np.ones(n), np.full(n, float(line.slope_sign))], axis=1)
            scale[dof < 0] = 0.0
            xs.append(x)
            slot_dof.append(np.where(dof < 0, 0, dof).ravel())
            slot_scale.append(scale.ravel())
            first.append(start)
            last.append(start + n - 1)
            start += n
        self.node_x = np.concatenate(xs)
        self.slot_dof = np.concatenate(slot_dof)
        """(2 n_nodes,) DOF of each slot (0 for a fixed DOF, whose weight is zero)."""
        self.slot_scale = np.concatenate(slot_scale)
        """(2 n_nodes,) 1 for w, slope_sign for slopes, 0 for fixed DOFs."""
        self.rail_first = np.array(first, dtype=np.int64)
        self.rail_last = np.array(last, dtype=np.int64)
        n_nodes = self.node_x.size
        # One sorted key over all rails: key = clip(x - xmin, -1, extent + 1) + rail * shift.
        # A contact before its rail lands on the previous rail's last node (or on the sentinel
        # index -1), one after it on its rail's last node: both start no element, and their
        # rows of the element tables below are zero, so no masks are needed per step.
        self._xmin = float(self.node_x.min())
        extent = float(self.node_x.max()) - self._xmin
        self._key_hi = extent + 1.0
        self._shift = extent + 3.0
        rail_of_node = np.repeat(np.arange(self.n_rails), self.rail_last - self.rail_first + 1)
        keys = (self.node_x - self._xmin) + rail_of_node * self._shift
        # searched keys: a rail's last node one ulp up, so x exactly there is in the last element
        self._keys = keys.copy()
        self._keys[self.rail_last] = np.nextafter(keys[self.rail_last], np.inf)
        # Element tables indexed by the first node i, one extra zero row for index -1.
        is_elem = np.ones(n_nodes + 1, dtype=bool)
        is_elem[self.rail_last] = False
        is_elem[-1] = False
        self._is_elem = is_elem
        h = np.ones(n_nodes + 1)
        h[:-2] = np.diff(self.node_x)
        h[~is_elem] = 1.0
        self._inv_h = 1.0 / h
        self._key0 = np.append(keys, 0.0)
        blocks = 2 * np.arange(n_nodes)[:, None] + np.arange(4)
        blocks = np.minimum(blocks, self.slot_dof.size - 1)
        elem_scale = np.zeros((n_nodes + 1, 4))
        factor = np.stack([np.ones(n_nodes), h[:-1], np.ones(n_nodes), h[:-1]], axis=1)
        elem_scale[:-1] = self.slot_scale[blocks] * factor
        elem_scale[~is_elem] = 0.0
        # weights = [1, xi, xi^2, xi^3] @ coef[i]: Hermite monomial coefficients (rows: powers,
        # columns: H1..H4) times each element's slot scales.
        hermite = np.array(
            [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [-3.0, -2.0, 3.0, -1.0],
                [2.0, 1.0, -2.0, 1.0],
            ]
        )
        self._coef = np.ascontiguousarray(hermite[None, :, :] * elem_scale[:, None, :])
        self._elem_dofs = np.zeros((n_nodes + 1, 4), dtype=np.int64)
        self._elem_dofs[:-1] = self.slot_dof[blocks]
        self.rail_x0 = self.node_x[self.rail_first]
        self.rail_x1 = self.node_x[self.rail_last]

    @property
    def n_slots(self) -> int:
        """Number of slots (two per rail node)."""
        return int(self.slot_dof.size)

    def check(
        self, x: NDArray, rail: NDArray, force: NDArray | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Validate contact arrays (1-D, one length, known rails, finite); return x, rail."""
        x = np.asarray(x, dtype=float)
        rail = np.asarray(rail)
        if x.ndim != 1 or rail.shape != x.shape:
            msg = f"contacts: x {x.shape} and rail {rail.shape} must be 1-D of one length"
            raise LoadError(msg)
        if force is not None and np.shape(force) != x.shape:
            msg = f"contacts: force {np.shape(force)} must have the shape of x {x.shape}"
            raise LoadError(msg)
        if x.size and not (0 <= rail.min() and rail.max() < self.n_rails):
            msg = f"contacts: rail index in [{rail.min()}, {rail.max()}], model has {self.n_rails}"
            raise LoadError(msg)
        # a sum is finite iff every term is (short of overflow near 1e308): one scalar test
        total = float(np.add.reduce(x)) + (0.0 if force is None else float(np.sum(force)))
        if not math.isfinite(total):
            msg = "contacts: positions x and forces must be finite"
            raise LoadError(msg)
        return x, rail.astype(np.int64, copy=False)

    def locate(self, x: NDArray, rail: NDArray) -> ContactInterpolation:
        """Element and Hermite weights of contacts at ``x`` on rails ``rail`` (validated)."""
        x, rail = self.check(x, rail)
        return self.locate_checked(x, rail)

    def locate_checked(self, x: NDArray, rail: NDArray) -> ContactInterpolation:
        """:meth:`locate` for arrays that already passed :meth:`check` (the per-step path)."""
        key = np.maximum(x - self._xmin, -1.0)
        np.minimum(key, self._key_hi, out=key)
        key += rail * self._shift
        i = np.searchsorted(self._keys, key, side="right") - 1
        # take() gathers the same rows as fancy indexing, with less overhead per call
        xi = (key - self._key0.take(i)) * self._inv_h.take(i)
        powers = np.empty((xi.size, 4))
        powers[:, 0] = 1.0
        powers[:, 1] = xi
        np.multiply(xi, xi, out=powers[:, 2])
        np.multiply(powers[:, 2], xi, out=powers[:, 3])
        weights = np.einsum("ck,ckj->cj", powers, self._coef.take(i, axis=0))
        return ContactInterpolation(i, weights, self._is_elem.take(i))

    def dofs(self, where: ContactInterpolation) -> NDArray[np.int64]:
        """(n, 4) model DOFs of the weights (0 where the weight is zero for a fixed DOF)."""
        return self._elem_dofs[where.node]

    def matrix(self, x: NDArray, rail: NDArray) -> sparse.csr_matrix:
        """The interpolation matrix N (n_contacts x n_dof): w_rail = N u, nodal loads = N^T f."""
        where = self.locate(x, rail)
        n = where.node.size
        rows = np.repeat(np.arange(n), 4)
        return sparse.csr_matrix(
            (where.weights.ravel(), (rows, self.dofs(where).ravel())), shape=(n, self.n_dof)
        )

    def load_vector(self, where: ContactInterpolation, force: NDArray) -> NDArray[np.float64]:
        """Consistent nodal load N^T f (n_dof,) of contact forces ``force``."""
        w = where.weights * np.asarray(force, dtype=float)[:, None]
        return np.bincount(self.dofs(where).ravel(), w.ravel(), minlength=self.n_dof)

    def interpolate(self, where: ContactInterpolation, u: NDArray) -> NDArray[np.float64]:
        """N u for nodal fields ``u`` (n_dof,) or (n_dof, k): (n,) or (n, k)."""
        vals = np.asarray(u)[self.dofs(where)]
        if vals.ndim == 2:
            return np.einsum("ck,ck->c", vals, where.weights)
        return np.einsum("ckj,ck->cj", vals, where.weights)
