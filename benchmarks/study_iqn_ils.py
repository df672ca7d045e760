"""IQN-ILS against interface Newton on the reference viaduct's three tracks (issue 13).

For each track (direct rail on the deck: scenarios/shinkansen-viaduct.toml; slab:
scenarios/shinkansen-viaduct-slab.toml; ballasted: the latter with track.structure.kind) and
time step, runs the 16-car case with coupling.acceleration = 'newton' and 'iqn-ils' (the
scenario's IQN-ILS settings, or those given) and prints a Markdown table: how the run ended,
mean and largest iterations per step, Newton's peak accelerations (Gal) and IQN-ILS's largest
difference from them, and the coupling's loop gain rho(dh/dF) (spectral radius of the
evaluation's Jacobian from Newton's exact linearisation, every 10th step): what decides how
hard the fixed point is for a secant method (docs/coupling-stability.md, IQN-ILS).

    .venv/bin/python benchmarks/study_iqn_ils.py [--dts 0.002 0.001] [--tracks slab]
        [--iqn-filter 1e-2] [--iqn-relaxation 0.1]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import tomllib
from pathlib import Path

import h5py
import numpy as np

from cosim.coupling import schemes
from cosim.runner import run_scenario
from cosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "scenarios" / "shinkansen-viaduct.toml"
SLAB = ROOT / "scenarios" / "shinkansen-viaduct-slab.toml"
TRACKS = ("direct", "slab", "ballasted")


def _loop_gains(step_every: int = 10):
    """Record ``rho(dh/dF)`` of every ``step_every``-th implicit step (wraps the scheme)."""
    gains: list[float] = []
    advance = schemes.ImplicitScheme.advance

    def recording(self, step, time, dt, x, r, guess):
        result = advance(self, step, time, dt, x, r, guess)
        if self._linearise and step % step_every == 0:
            lin = self.port.linearisation()
            n = guess.size
            G = np.column_stack([lin.flexibility.matvec(e) for e in np.eye(n)])
            gains.append(float(np.max(np.abs(np.linalg.eigvals(lin.tangent[:, None] * G)))))
        return result

    return gains, advance, recording


def run(track: str, dt: float, acceleration: str, iqn: dict, out: Path) -> dict:
    """One run of the 16-car case on ``track``; its ending, iterations, peaks and loop gain."""
    data = tomllib.loads((REFERENCE if track == "direct" else SLAB).read_text())
    if track == "ballasted":
        data["track"]["structure"]["kind"] = "ballasted"
    data["integrator"]["dt"] = dt
    data["coupling"]["acceleration"] = acceleration
    data["coupling"]["driver"] = "python"  # the same loop for both, so the gain can be read
    data["coupling"].update(iqn)
    data["output"]["mcap"] = False
    name = f"{track} dt={dt} {acceleration}"
    scenario = parse_scenario(data, name, base_dir=SLAB.parent)
    out.mkdir(parents=True, exist_ok=True)
    gains, advance, recording = _loop_gains()
    schemes.ImplicitScheme.advance = recording
    try:
        outcome = run_scenario(scenario, out / name.replace(" ", "_"), report=False)
    finally:
        schemes.ImplicitScheme.advance = advance
    with h5py.File(outcome.results, "r") as f:
        iterations = f["coupling/iterations"][:]
    return {
        "status": "completed" if outcome.error is None else str(outcome.error),
        "mean": float(iterations.mean()) if iterations.size else float("nan"),
        "max": int(iterations.max()) if iterations.size else 0,
        "peaks": {p: s["max_abs_gal"] for p, s in outcome.summary.get("points", {}).items()},
        "gain": max(gains) if gains else None,
        "wall": outcome.summary.get("wall_time_s", float("nan")),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dts", type=float, nargs="+", default=[0.002, 0.001])
    parser.add_argument("--tracks", nargs="+", choices=TRACKS, default=list(TRACKS))
    parser.add_argument("--iqn-filter", type=float, default=None)
    parser.add_argument("--iqn-relaxation", type=float, default=None)
    args = parser.parse_args()
    iqn = {
        k: v
        for k, v in (("iqn_filter", args.iqn_filter), ("iqn_relaxation", args.iqn_relaxation))
        if v is not None
    }
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f}; IQN-ILS {iqn or 'defaults'}")
    print(
        "\n| track | dt (s) | loop gain | Newton it. mean/max | IQN-ILS it. mean/max | "
        "IQN-ILS ended | peaks Newton (Gal) | largest IQN-ILS - Newton (Gal) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for track in args.tracks:
            for dt in args.dts:
                newton = run(track, dt, "newton", {}, Path(tmp))
                quasi = run(track, dt, "iqn-ils", iqn, Path(tmp))
                peaks = " / ".join(f"{v:.2f}" for v in newton["peaks"].values())
                if quasi["status"] == "completed":
                    diff = max(abs(quasi["peaks"][p] - v) for p, v in newton["peaks"].items())
                    ended, diff_text = "completed", f"{diff:.2g}"
                else:
                    ended, diff_text = quasi["status"].split(";")[0], "-"
                print(
                    f"| {track} | {dt:g} | {newton['gain']:.2f} | {newton['mean']:.2f} / "
                    f"{newton['max']} | {quasi['mean']:.2f} / {quasi['max']} | {ended} | "
                    f"{peaks} | {diff_text} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
