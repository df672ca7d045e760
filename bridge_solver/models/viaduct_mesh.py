"""Hexahedral mesh of one viaduct block: a rectilinear grid through every box face, cells kept
where they fall inside the concrete.

Every face of every box of :func:`~bridge_solver.models.viaduct_design.block_boxes` (and any
extra grid line asked for, e.g. the rail lines) is a grid plane, each interval is split into
equal cells no longer than ``mesh_size``, and a cell belongs to the mesh when its centre lies
in a box. The mesh is therefore conforming (members share nodes on their interfaces) and made
of rectangular bricks, for which the incompatible-mode hex8 is free of shear locking.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge_solver.elements.hex8 import NODE_XI
from bridge_solver.errors import ModelError
from bridge_solver.models.viaduct_design import ViaductDesign, block_boxes

__all__ = ["BlockMesh", "block_mesh", "grid_lines"]


@dataclass(frozen=True)
class BlockMesh:
    """Nodes (block-local x), brick connectivity and the member index of every element."""

    nodes: NDArray[np.float64]
    conn: NDArray[np.int64]
    member: NDArray[np.int64]
    member_names: tuple[str, ...]
    x_lines: NDArray[np.float64]
    y_lines: NDArray[np.float64]
    z_lines: NDArray[np.float64]


def grid_lines(breaks: ArrayLike, mesh_size: float) -> NDArray[np.float64]:
    """Sorted unique ``breaks`` with every interval split into equal parts <= ``mesh_size``."""
    b = np.unique(np.round(np.asarray(breaks, dtype=float), 9))
    parts = [b[:1]]
    for a, c in itertools.pairwise(b):
        n = max(1, int(np.ceil((c - a) / mesh_size - 1e-9)))
        parts.append(np.linspace(a, c, n + 1)[1:])
    return np.concatenate(parts)


def block_mesh(
    design: ViaductDesign,
    mesh_size: float,
    extra_x: ArrayLike = (),
    extra_y: ArrayLike = (),
) -> BlockMesh:
    """Brick mesh of one block with cells no larger than ``mesh_size`` (m) in each direction.

    Raises:
        ModelError: ``mesh_size`` not positive.
    """
    if not np.isfinite(mesh_size) or mesh_size <= 0:
        msg = f"mesh_size = {mesh_size!r}, must be a positive length in m"
        raise ModelError(msg)
    boxes = block_boxes(design)
    names = tuple(dict.fromkeys(b.member for b in boxes))
    xs = grid_lines([v for b in boxes for v in (b.x0, b.x1)] + list(extra_x), mesh_size)
    ys = grid_lines([v for b in boxes for v in (b.y0, b.y1)] + list(extra_y), mesh_size)
    zs = grid_lines([v for b in boxes for v in (b.z0, b.z1)], mesh_size)
    nx, ny, nz = len(xs) - 1, len(ys) - 1, len(zs) - 1
    member = np.full((nx, ny, nz), -1, dtype=np.int64)
    cx, cy, cz = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1]), 0.5 * (zs[1:] + zs[:-1])
    for b in boxes:
        ix = np.flatnonzero((cx > b.x0) & (cx < b.x1))
        iy = np.flatnonzero((cy > b.y0) & (cy < b.y1))
        iz = np.flatnonzero((cz > b.z0) & (cz < b.z1))
        member[np.ix_(ix, iy, iz)] = names.index(b.member)
    i, j, k = np.nonzero(member >= 0)
    offs = ((NODE_XI + 1) / 2).astype(np.int64)  # (8, 3) corner offsets in hex8 order
    grid_id = ((i[:, None] + offs[:, 0]) * (ny + 1) + (j[:, None] + offs[:, 1])) * (nz + 1) + (
        k[:, None] + offs[:, 2]
    )
    used, conn = np.unique(grid_id, return_inverse=True)
    conn = conn.reshape(grid_id.shape)
    gi, rest = np.divmod(used, (ny + 1) * (nz + 1))
    gj, gk = np.divmod(rest, nz + 1)
    nodes = np.column_stack([xs[gi], ys[gj], zs[gk]])
    return BlockMesh(nodes, conn, member[i, j, k], names, xs, ys, zs)
