"""Explicit coupling schemes against their stability limit (docs/coupling-stability.md).

Runs the quick case and the reference case with the Jacobi and Gauss-Seidel schemes at
communication steps from 1 ms down to 1/16 ms, with the divergence guard off, and prints, per
run: the communication step, Omega = omega dt of the wheel-on-contact mode, the undamped
model's growth over the run, the largest force / static load, and the largest difference
from the implicit run at the same step (deck accelerations, contact forces; relative to the
implicit maxima). Stable means no force beyond 3x static (the implicit runs stay below 1.5x).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/study_explicit_stability.py [--quick-only]
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

from cosim.coupling.stability import explicit_spectral_radius
from cosim.runner import run_scenario
from cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "quick": (ROOT / "scenarios/quick.toml", 161.0),
    "reference": (ROOT / "scenarios/shinkansen-viaduct-direct.toml", 175.0),
}
"""Scenario and its wheel-on-contact mode (Hz, as `cosim validate` prints it)."""
OFF = {"max_force_ratio": 1e9, "max_wheel_displacement": 1e9, "max_acceleration": 1e12}


def run(path: Path, out: Path, **overrides) -> dict:
    scenario = load_scenario(
        path, {"output.mcap": False, "output.report": False, "coupling.guard": OFF, **overrides}
    )
    outcome = run_scenario(scenario, out)
    with h5py.File(outcome.results) as f:
        return {
            "force": f["contact/force"][()],
            "static": f["wheels/static_load"][()],
            "acc": np.stack([g["acceleration"][()] for g in f["observation"].values()]),
            "steps": int(f.attrs["steps_completed"]),
        }


def main() -> None:
    cases = ["quick"] if "--quick-only" in sys.argv else list(CASES)
    print(
        "| case | scheme | sub-steps | comm. step (ms) | Omega | undamped growth over run | "
        "max F / static | deck error vs implicit | force error vs implicit | verdict |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            path, f_contact = CASES[case]
            for n in (1, 2, 4, 8, 16):
                dt = 1e-3 / n
                # the independent answer: the implicit scheme at the same communication step
                ref = run(path, Path(tmp) / f"{case}-implicit-{n}", **{"integrator.dt": dt})
                for scheme in ("jacobi", "gauss-seidel"):
                    r = run(path, Path(tmp) / f"{case}-{scheme}-{n}",
                            **{"coupling.scheme": scheme, "coupling.substeps": n})  # fmt: skip
                    m = min(r["acc"].shape[1], ref["acc"][:, ::n].shape[1])
                    a_ref, f_ref = ref["acc"][:, ::n][:, :m], ref["force"][::n][:m]
                    acc_err = np.max(np.abs(r["acc"][:, :m] - a_ref)) / np.max(np.abs(a_ref))
                    f_err = np.max(np.abs(r["force"][:m] - f_ref)) / np.max(f_ref)
                    ratio = float(np.max(r["force"] / r["static"]))
                    omega_dt = 2 * math.pi * f_contact * dt
                    rho = explicit_spectral_radius(scheme, omega_dt)
                    log_growth = r["steps"] * n * math.log(rho)
                    growth = f"{math.exp(log_growth):.3g}" if log_growth < 700 else "> 1e300"
                    print(
                        f"| {case} | {scheme} | {n} | {dt * 1e3:.3g} | {omega_dt:.3f} | "
                        f"{growth} | {ratio:.2f} | {acc_err:.2%} | {f_err:.2%} | "
                        f"{'stable' if ratio < 3 else 'UNSTABLE'} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
