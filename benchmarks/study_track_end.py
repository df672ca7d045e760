"""Where the modelled track ends: wheel lift-off there and what the end does to the bridge's
answers (docs/track-structure.md, "Track ends").

Runs scenarios/shinkansen-viaduct.toml (seed 1 alone, no ROS) at each ``--speeds`` (km/h) for
each ``--transitions`` (track.transition_length, m: the modelled track's end moves that far past
the bridge) and prints, per run, the contact-loss events (count, largest gap, where) and per
observation point the maximum and RMS vertical acceleration (Gal, unfiltered and 40 Hz), with
each point's change (%) from the first transition length at the same speed.
``--end-length`` / ``--end-stiffening`` override bridge_solver.models.track's END_LENGTH /
END_STIFFENING in the runs (a study of the end grading; the scenario has no field for them);
``--set`` passes a further override to every run.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/study_track_end.py \\
        [--speeds 240 270] [--transitions 20 40 60]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "scenarios" / "shinkansen-viaduct.toml"
POINTS = ("point-1", "point-2", "point-3")
MEASURES = ("max_abs_gal", "rms_gal", "max_abs_gal_filtered", "rms_gal_filtered")

_RUN = """
import sys
import bridge_solver.models.track as t
if {length!r} is not None:
    t.END_LENGTH = {length!r}
if {factor!r} is not None:
    t.END_STIFFENING = {factor!r}
from cosim.cli import main
sys.exit(main())
"""


def run(speed_kmh: float, transition: float, out: Path, length: float | None,
        factor: float | None, sets: tuple[str, ...] = ()) -> dict:  # fmt: skip
    """One run's JSON summary plus its contact-loss events."""
    args = [sys.executable, "-c", _RUN.format(length=length, factor=factor), "run",
            str(REFERENCE), "--no-ros", "--set", "track.irregularity.seeds=[]",
            "--set", f"motion.speed={speed_kmh / 3.6!r}",
            "--set", f"track.transition_length={transition!r}",
            *(x for kv in sets for x in ("--set", kv)),
            "--out", str(out), "--overwrite", "--json"]  # fmt: skip
    done = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, check=False)
    if done.returncode != 0:
        raise SystemExit(f"run failed ({speed_kmh} km/h, {transition} m):\n{done.stderr}")
    summary = json.loads(done.stdout)
    with h5py.File(out / "results.h5", "r") as f:
        ev = f["contact/loss_events"][:]
        t = f["contact/time"][:]
        pos = f["contact/position"][:]
    where = [float(pos[np.searchsorted(t, e["time"]), e["wheel"]]) for e in ev]
    summary["_losses"] = (len(ev), float(ev["largest_gap"].max()) if len(ev) else 0.0,
                          (min(where), max(where)) if where else None)  # fmt: skip
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[240.0, 270.0])
    ap.add_argument("--transitions", type=float, nargs="+", default=[20.0, 40.0, 60.0])
    ap.add_argument("--end-length", type=float, default=None)
    ap.add_argument("--end-stiffening", type=float, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a further scenario override for every run (as cosim run --set)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for v in a.speeds:
            base = None
            for tr in a.transitions:
                s = run(v, tr, Path(tmp) / f"r{v:g}-{tr:g}", a.end_length, a.end_stiffening,
                      tuple(a.set))
                n, gap, where = s["_losses"]
                at = f"x {where[0]:.2f}..{where[1]:.2f} m" if where else "-"
                print(f"\n{v:g} km/h, transition {tr:g} m: {n} contact losses, largest gap "
                      f"{gap * 1e6:.2f} um, {at}")  # fmt: skip
                print("| point | max | RMS | max 40 Hz | RMS 40 Hz |")
                print("|---|---|---|---|---|")
                obs = s["points"]
                for p in POINTS:
                    vals = [obs[p][m] for m in MEASURES]
                    if base is None or p not in base:
                        cells = [f"{x:.2f}" for x in vals]
                    else:
                        cells = [f"{x:.2f} ({100 * (x / b - 1):+.2f} %)"
                                 for x, b in zip(vals, base[p], strict=True)]  # fmt: skip
                    print(f"| {p} | " + " | ".join(cells) + " |")
                if base is None:
                    base = {p: [obs[p][m] for m in MEASURES] for p in POINTS}


if __name__ == "__main__":
    main()
