"""Benchmark: the 3-block solid viaduct at >= 100k DOFs.

Prints the build/assembly time, the factorisation time of the HHT effective matrix, the time of
one full-order HHT-alpha step, and the time for 200 modes by shift-invert Lanczos (eigsh with a
SuperLU factor of ``K - sigma M``; scipy's default column ordering and the symmetric minimum-
degree ordering, which suits 3D meshes much better). Not collected by pytest.

Usage: .venv/bin/python benchmarks/bench_solid_viaduct.py [mesh_size_m] [n_modes]
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.sparse import linalg as sla

from bridge_solver.full import FullOrderStepper
from bridge_solver.models.viaduct_solid import solid_viaduct


def _eigsh_mmd(K, M, n_modes: int, sigma: float) -> tuple[np.ndarray, float, float]:
    t0 = time.perf_counter()
    lu = sla.splu((K - sigma * M).tocsc(), permc_spec="MMD_AT_PLUS_A")
    t_fac = time.perf_counter() - t0
    op = sla.LinearOperator(K.shape, matvec=lu.solve, dtype=float)
    w2, _ = sla.eigsh(K, k=n_modes, M=M, sigma=sigma, which="LM", OPinv=op)
    return np.sort(np.sqrt(np.maximum(w2, 0)) / (2 * np.pi)), t_fac, time.perf_counter() - t0


def main() -> None:
    mesh_size = float(sys.argv[1]) if len(sys.argv) > 1 else 0.4
    n_modes = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    t0 = time.perf_counter()
    model = solid_viaduct(mesh_size=mesh_size)
    t_build = time.perf_counter() - t0
    print(f"solid viaduct, 3 blocks, mesh {mesh_size} m: {model.n_dof} free DOFs, "
          f"K nnz {model.K.nnz}, {model.meta['n_elements']} bricks")  # fmt: skip
    print(f"  build + assembly (mesh, element matrices, COO->CSR, T^T K T): {t_build:.2f} s")
    t0 = time.perf_counter()
    stepper = FullOrderStepper(model, dt=1e-3, alpha=-0.1, rayleigh_frequencies_hz=(2.6, 30.0))
    print(f"  HHT effective matrix (Rayleigh C) + SuperLU factorisation: "
          f"{time.perf_counter() - t0:.2f} s")  # fmt: skip
    x = np.array([10.0, 10.0])
    rail = np.array([0, 1])
    force = np.array([-80e3, -80e3])
    stepper.step(x, rail, force)
    t0 = time.perf_counter()
    n_steps = 5
    for _ in range(n_steps):
        stepper.step(x, rail, force)
    print(f"  one full-order HHT step: {(time.perf_counter() - t0) / n_steps * 1e3:.1f} ms")
    del stepper
    sigma = -((2 * np.pi * 0.01) ** 2)
    freq, t_fac, t_all = _eigsh_mmd(model.K, model.M, n_modes, sigma)
    print(f"  {n_modes} modes, shift-invert eigsh (SuperLU, MMD_AT_PLUS_A): {t_all:.1f} s "
          f"(factorisation {t_fac:.1f} s); {freq[0]:.3f} .. {freq[-1]:.2f} Hz")  # fmt: skip
    print("  first modes (Hz): " + " ".join(f"{f:.3f}" for f in freq[:8]))


if __name__ == "__main__":
    main()
