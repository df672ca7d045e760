"""Assembly time of a large frame model (a 3D lattice of frame elements, ~100k DOFs).

Prints the time of each stage: element matrices, COO -> CSR assembly, constraint
transformation and T^T K T / T^T M T. Run: ``.venv/bin/python benchmarks/bench_assembly.py [n]``
(``n`` nodes per lattice edge along x; default 700 -> about 100k DOFs). The solid (hex8) model's
assembly benchmark belongs with the viaduct work.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from bridge_solver.assembly import ModelBuilder
from bridge_solver.elements.beam3d import FrameSection, frame_element_matrices


def lattice(nx: int, ny: int = 5, nz: int = 5, h: float = 0.5) -> ModelBuilder:
    """A lattice of frame members along x, y and z, fixed at z = 0, with rigid-linked rails."""
    b = ModelBuilder()
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    nodes = b.add_nodes(np.c_[ix.ravel(), iy.ravel(), iz.ravel()] * h).reshape(nx, ny, nz)
    sec = FrameSection(E=3e10, G=1.25e10, A=0.1, Iy=1e-3, Iz=1e-3, J=2e-3, rho=2500.0)
    pairs = [
        (nodes[:-1].ravel(), nodes[1:].ravel()),
        (nodes[:, :-1].ravel(), nodes[:, 1:].ravel()),
        (nodes[:, :, :-1].ravel(), nodes[:, :, 1:].ravel()),
    ]
    for ni, nj in pairs:
        b.add_frame_elements(ni, nj, sec, timoshenko=True)
    b.constraints.fix(nodes[:, :, 0].ravel())
    # two rails over the top middle line, rigidly linked (exercises the constraint path)
    top = nodes[:, ny // 2, -1]
    for y in (0.7, -0.7):
        xyz = b.node_xyz[top] + [0.0, y, 0.2]
        rail = b.add_nodes(xyz)
        b.add_frame_elements(rail[:-1], rail[1:], sec)
        b.constraints.rail_link(top, rail)
    return b


def main(nx: int = 700) -> None:
    """Build, time and print."""
    t0 = time.perf_counter()
    b = lattice(nx)
    t1 = time.perf_counter()
    sys_ = b.assemble()
    t2 = time.perf_counter()
    n_elem = sum(len(blk.conn) for blk in b._blocks)  # benchmark introspection
    print(f"lattice {nx}x5x5: {b.n_nodes} nodes, {n_elem} frame elements")
    print(f"full DOFs {sys_.K_full.shape[0]}, free DOFs {sys_.n_free}, nnz(K) {sys_.K.nnz}")
    print(f"element matrices (vectorised)     {t1 - t0:7.3f} s")
    print(f"assemble + constraints + T^T K T  {t2 - t1:7.3f} s")
    x = np.linspace(0.0, 1.0, 10001)
    pts = np.c_[x, 0 * x, 0 * x]
    t3 = time.perf_counter()
    frame_element_matrices(pts[:-1], pts[1:], FrameSection(1, 1, 1, 1, 1, 1, 1), None, True)
    per = (time.perf_counter() - t3) / 10000 * 1e6
    print(f"element kernel alone (10000 Timoshenko elements): {per:.1f} us/element")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 700)
