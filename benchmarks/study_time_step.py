"""Time-step and irregularity-seed study of the reference case (docs/time-step-study.md).

Runs scenarios/shinkansen-viaduct-direct.toml (the reference case on the direct rail, the
reference before issue 13) at dt = 0.01, 0.005, 0.002 and 0.001 s (one seed), then
several irregularity seeds at chosen steps, and prints Markdown tables of the maximum and RMS
vertical acceleration (Gal) at the observation points, unfiltered and after the scenario's
low-pass filter, with iterations, contact losses and wall time.

    .venv/bin/python benchmarks/study_time_step.py [--seeds 1 2 3 4 5] [--seed-dts 0.01 0.001]
"""

from __future__ import annotations

import argparse
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from cosim.runner import run_scenario
from cosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "scenarios" / "shinkansen-viaduct-direct.toml"


def run(dt: float, seed: int, out: Path) -> dict:
    data = tomllib.loads(REFERENCE.read_text())
    data["integrator"]["dt"] = dt
    data["integrator"]["allow_coarse_step"] = True  # the study runs the refused coarse steps too
    data["track"]["irregularity"]["seed"] = seed
    data["output"]["mcap"] = False
    scenario = parse_scenario(data, f"reference dt={dt} seed={seed}", base_dir=REFERENCE.parent)
    outcome = run_scenario(scenario, out / f"dt{dt:g}-seed{seed}", report=False)
    if outcome.error is not None:
        return {"dt": dt, "seed": seed, "error": str(outcome.error), **outcome.summary}
    return {"dt": dt, "seed": seed, **outcome.summary}


def table(rows: list[dict], key: str) -> str:
    points = list(rows[0]["points"])
    head = "| dt (s) | seed | " + " | ".join(
        f"{p} max | {p} RMS | {p} max 40 Hz | {p} RMS 40 Hz" for p in points
    )
    lines = [head + " | iterations | contact losses | wall (s) |"]
    lines.append("|" + "---|" * (2 + 4 * len(points) + 3))
    for r in rows:
        cells = []
        for p in points:
            s = r["points"][p]
            cells += [
                f"{s['max_abs_gal']:.1f}",
                f"{s[key]:.1f}",
                f"{s['max_abs_gal_filtered']:.1f}",
                f"{s[key + '_filtered']:.1f}",
            ]
        lines.append(
            f"| {r['dt']:g} | {r['seed']} | " + " | ".join(cells) + f" | {r['mean_iterations']:.2f}"
            f" | {r['contact_loss_count']} | {r['wall_time_s']:.1f} |"
        )
    return "\n".join(lines)


def spread(rows: list[dict]) -> str:
    points = list(rows[0]["points"])
    lines = ["| dt (s) | point | max mean +/- std (Gal) | RMS mean +/- std (Gal) | seeds |"]
    lines.append("|---|---|---|---|---|")
    for dt in sorted({r["dt"] for r in rows}, reverse=True):
        sel = [r for r in rows if r["dt"] == dt]
        for p in points:
            mx = np.array([r["points"][p]["max_abs_gal"] for r in sel])
            rms = np.array([r["points"][p]["rms_gal"] for r in sel])
            lines.append(
                f"| {dt:g} | {p} | {mx.mean():.1f} +/- {mx.std(ddof=1):.1f} | "
                f"{rms.mean():.1f} +/- {rms.std(ddof=1):.1f} | {len(sel)} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dts", type=float, nargs="+", default=[0.01, 0.005, 0.002, 0.001])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--seed-dts", type=float, nargs="+", default=[0.01, 0.001])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        steps = [run(dt, 1, out) for dt in args.dts]
        print("## Time step (seed 1; RMS over the whole record)\n")
        print(table(steps, "rms_gal"))
        print("\n## Time step (seed 1; RMS while the train is on the bridge)\n")
        print(table(steps, "rms_gal_passage"))
        seeds = [run(dt, seed, out) for dt in args.seed_dts for seed in args.seeds]
        print("\n## Irregularity seeds\n")
        print(table(seeds, "rms_gal"))
        print()
        print(spread(seeds))


if __name__ == "__main__":
    main()
