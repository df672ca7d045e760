"""How the reference case's modelling choices move the answer (docs/reference-case-settings.md).

The modelling notes of the reference case name the settings that dominate the observation-point
accelerations. This runs scenarios/shinkansen-viaduct-direct.toml (the reference case on the
direct rail, the reference before issue 13; dt = 1 ms, seed 1) varying one at a time and
prints Markdown tables of max / RMS vertical acceleration (Gal, whole record,
unfiltered and 40 Hz low-passed):

- modes kept: cut-off 50, 80, 100 Hz;
- bridge ends: rail transition length 0 (rigid ground meets the cantilever tip), 20 m
  (default), 40 m, and the embankment foundation modulus halved and doubled;
- which cantilever: extra observation points at every cantilever tip of the three blocks.

    .venv/bin/python benchmarks/study_reference_settings.py
"""

from __future__ import annotations

import copy
import tempfile
import tomllib
from pathlib import Path

from cosim.runner import run_scenario
from cosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "scenarios" / "shinkansen-viaduct-direct.toml"
BASE = tomllib.loads(REFERENCE.read_text())
BASE["output"]["mcap"] = False


def run(label: str, data: dict, out: Path) -> dict:
    scenario = parse_scenario(data, label, base_dir=REFERENCE.parent)
    outcome = run_scenario(scenario, out / label, report=False)
    if outcome.error is not None:
        raise SystemExit(f"{label}: {outcome.error}")
    return outcome.summary


def row(label: str, summary: dict, points: list[str]) -> str:
    cells = []
    for p in points:
        s = summary["points"][p]
        cells.append(
            f"{s['max_abs_gal']:.1f} / {s['rms_gal']:.1f} "
            f"({s['max_abs_gal_filtered']:.1f} / {s['rms_gal_filtered']:.1f})"
        )
    return f"| {label} | " + " | ".join(cells) + f" | {summary['contact_loss_count']} |"


def header(points: list[str]) -> str:
    return (
        "| variant | "
        + " | ".join(f"{p} max / RMS (40 Hz)" for p in points)
        + " | contact losses |\n|"
        + "---|" * (len(points) + 2)
    )


def main() -> None:
    points = ["point-1", "point-2", "point-3"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        print("## Modes kept\n")
        print(header(points))
        for cutoff in (50.0, 80.0, 100.0):
            data = copy.deepcopy(BASE)
            data["bridge"]["modes"] = {"cutoff_hz": cutoff}
            print(row(f"modes to {cutoff:g} Hz", run(f"modes{cutoff:g}", data, out), points))
        print("\n## Bridge ends (rail over the embankment)\n")
        print(header(points))
        for length, modulus in ((0.0, 1e8), (20.0, 1e8), (40.0, 1e8), (20.0, 5e7), (20.0, 2e8)):
            data = copy.deepcopy(BASE)
            data["track"]["transition_length"] = length
            data["track"]["foundation_modulus"] = modulus
            label = f"transition {length:g} m, k = {modulus:.0e} N/m2"
            print(row(label, run(f"ends{length:g}-{modulus:.0e}", data, out), points))
        print("\n## Which cantilever (tips of the three blocks)\n")
        tips = {"tip-1-entry": 0.0, "tip-1-joint": 24.0, "tip-2-entry": 25.0,
                "tip-2-exit": 49.0, "tip-3-entry": 50.0, "tip-3-exit": 74.0}  # fmt: skip
        data = copy.deepcopy(BASE)
        data["observation"] = [{"name": n, "x": x, "y": 3.5} for n, x in tips.items()]
        summary = run("tips", data, out)
        print(header(list(tips)))
        print(row("reference", summary, list(tips)))


if __name__ == "__main__":
    main()
