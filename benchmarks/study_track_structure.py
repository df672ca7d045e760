"""The reference case with each track structure and irregularity band, as statistics over seeds
(docs/track-structure.md).

Runs scenarios/shinkansen-viaduct-direct.toml (no MCAP, no report) for every combination of
``--kinds`` (track.structure.kind) and ``--bands`` ("1-80m": the reference's 1-80 m; an
EN 13848 band name: its wavelengths) over ``--seeds`` irregularity seeds (the first band; the
others over the first ``--sens-seeds`` seeds), then the sensitivities (slab track, the first
``--sens-seeds`` seeds): pad stiffness halved and doubled,
CA mortar modulus divided and multiplied by 4, embankment (formation) modulus halved and
doubled, and the rail-roughness rows (ROUGHNESS_ROWS: 0.3-1 m of a roughness spectrum on top
of the reference band). Per point it prints the mean, standard deviation and largest value over
seeds of the maximum and RMS vertical acceleration (Gal, unfiltered and 40 Hz low-passed), as
Markdown, and writes every run's numbers to ``--json`` and a figure per point to ``--figures``.
``--only`` runs the cases whose label contains a given text; ``--from-json`` runs nothing and
prints the table and figures of earlier ``--json`` files together.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/study_track_structure.py \\
        [--seeds 1 2 3 4 5] [--workers 2] [--json track-study.json] [--figures figures/]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "scenarios" / "shinkansen-viaduct-direct.toml"
POINTS = ("point-1", "point-2", "point-3")
MEASURES = ("max_abs_gal", "rms_gal", "max_abs_gal_filtered", "rms_gal_filtered")
#: Rail-roughness wavelengths (m) of the roughness rows: from the shortest that dt = 1 ms
#: resolves at 75 m/s (4 x speed x dt) to the irregularity's shortest, 1 m.
ROUGHNESS_BAND = (0.3, 1.0)
#: Roughness rows: (track kind, roughness spectrum), on the reference band.
ROUGHNESS_ROWS = (("slab", "iso-3095"), ("slab", "average-network"),
                  ("ballasted", "average-network"))  # fmt: skip


def variant(kind: str, band: str, seed: int, structure: dict | None = None,
            foundation: float | None = None, roughness: str | None = None) -> dict:  # fmt: skip
    """The reference scenario with a track kind, band and seed (and overrides); with
    ``roughness`` (a spectrum name) the rail roughness of ROUGHNESS_BAND on top."""
    data = tomllib.loads(REFERENCE.read_text())
    data["output"] = {**data["output"], "mcap": False, "report": False}
    data["track"]["structure"] = {"kind": kind, **(structure or {})}
    irr = data["track"]["irregularity"]
    irr["seed"] = seed
    if band != "1-80m":
        irr.pop("wavelength_min", None)
        irr.pop("wavelength_max", None)
        irr["band"] = band
    if foundation is not None:
        data["track"]["foundation_modulus"] = foundation
    if roughness is not None:
        lo, hi = ROUGHNESS_BAND
        data["track"]["roughness"] = {"kind": "psd", "spectrum": roughness,
                                      "wavelength_min": lo, "wavelength_max": hi}  # fmt: skip
    return data


def run(label: str, data: dict) -> dict:
    """One run's per-point numbers (and contact losses)."""
    from cosim.runner import run_scenario
    from cosim.scenario import parse_scenario

    scenario = parse_scenario(data, label, base_dir=REFERENCE.parent)
    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_scenario(scenario, Path(tmp) / "run", report=False)
    if outcome.error is not None:
        return {"label": label, "error": str(outcome.error)}
    s = outcome.summary
    return {
        "label": label,
        "points": {p: {m: s["points"][p][m] for m in MEASURES} for p in POINTS},
        "contact_losses": s["contact_loss_count"],
        "wall_time_s": s["wall_time_s"],
    }


def statistics(runs: list[dict]) -> dict:
    """Per point and measure: mean, std (ddof=1), largest over the runs."""
    out: dict = {}
    for p in POINTS:
        out[p] = {}
        for m in MEASURES:
            v = np.array([r["points"][p][m] for r in runs])
            std = float(v.std(ddof=1)) if v.size > 1 else 0.0
            out[p][m] = {"mean": float(v.mean()), "std": std, "max": float(v.max())}
    return out


def table(rows: list[tuple[str, dict, int]]) -> str:
    head = "| case | seeds | " + " | ".join(
        f"{p} max: mean ± std, largest (40 Hz) | {p} RMS: mean ± std (40 Hz)" for p in POINTS
    )
    lines = [head + " |", "|" + "---|" * (2 + 2 * len(POINTS))]
    for label, st, n in rows:
        cells = []
        for p in POINTS:
            a, b = st[p]["max_abs_gal"], st[p]["max_abs_gal_filtered"]
            c, d = st[p]["rms_gal"], st[p]["rms_gal_filtered"]
            cells.append(f"{a['mean']:.1f} ± {a['std']:.1f}, {a['max']:.1f} "
                         f"({b['mean']:.1f} ± {b['std']:.1f}, {b['max']:.1f})")  # fmt: skip
            cells.append(f"{c['mean']:.1f} ± {c['std']:.1f} ({d['mean']:.1f} ± {d['std']:.1f})")
        lines.append(f"| {label} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figures(groups: dict[str, list[dict]], directory: Path) -> list[Path]:
    """Per point: the maximum (unfiltered and 40 Hz) of every case, mean and std over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    written = []
    labels = list(groups)
    stats = {k: statistics(v) for k, v in groups.items()}
    for p in POINTS:
        fig, ax = plt.subplots(figsize=(11, 5.5))
        x = np.arange(len(labels))
        for off, m, name in ((-0.2, "max_abs_gal", "unfiltered"),
                             (0.2, "max_abs_gal_filtered", "40 Hz low-pass")):  # fmt: skip
            mean = [stats[k][p][m]["mean"] for k in labels]
            std = [stats[k][p][m]["std"] for k in labels]
            ax.bar(x + off, mean, 0.4, yerr=std, capsize=3, label=name)
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("max |a| (Gal), mean ± std over seeds")
        ax.set_title(f"{p}: track structure and irregularity band")
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        path = directory / f"track-{p}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", nargs="+", default=["direct", "slab", "ballasted"])
    parser.add_argument("--bands", nargs="+", default=["1-80m", "D1+D2"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4, 5])
    parser.add_argument(
        "--sens-seeds", type=int, default=5, help="seeds per sensitivity and further band"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None, help="write every run's numbers")
    parser.add_argument("--figures", type=Path, default=None, help="folder for the figures")
    parser.add_argument("--only", nargs="+", default=None,
                        help="run only the cases whose label contains one of these")  # fmt: skip
    parser.add_argument("--from-json", nargs="+", type=Path, default=None,
                        help="run nothing: table and figures of these --json files")  # fmt: skip
    args = parser.parse_args()
    if args.from_json is not None:
        merged: dict[str, list[dict]] = {}
        for path in args.from_json:
            for key, runs in json.loads(path.read_text())["groups"].items():
                if runs:  # a batch written part-way lists its cases still to run, empty
                    merged.setdefault(key, []).extend(runs)
        report(merged, args)
        return

    jobs: dict[str, list[tuple[str, dict]]] = {}
    for band in args.bands:
        for kind in args.kinds:
            seeds = args.seeds if band == args.bands[0] else args.seeds[: args.sens_seeds]
            key = f"{kind}, {band}"
            jobs[key] = [(f"{kind}-{band}-s{s}", variant(kind, band, s)) for s in seeds]
    sens_seeds = args.seeds[: args.sens_seeds]
    sensitivities = {
        "slab, pads 30 MN/m": {"pad_stiffness": 3.0e7},
        "slab, pads 120 MN/m": {"pad_stiffness": 1.2e8},
        "slab, mortar 1e9 N/m3": {"slab": {"mortar_modulus": 1.0e9}},
        "slab, mortar 1.6e10 N/m3": {"slab": {"mortar_modulus": 1.6e10}},
    }
    for key, structure in sensitivities.items():
        jobs[key] = [(f"{key}-s{s}", variant("slab", "1-80m", s, structure)) for s in sens_seeds]
    for modulus in (5.0e7, 2.0e8):
        key = f"slab, embankment {modulus:.0e} N/m2"
        jobs[key] = [(f"{key}-s{s}", variant("slab", "1-80m", s, foundation=modulus))
                     for s in sens_seeds]  # fmt: skip
    for kind, spectrum in ROUGHNESS_ROWS:
        lo, hi = ROUGHNESS_BAND
        key = f"{kind}, 1-80m + roughness {spectrum} {lo:g}-{hi:g}m"
        jobs[key] = [(f"{key}-s{s}", variant(kind, "1-80m", s, roughness=spectrum))
                     for s in args.seeds]  # fmt: skip
    if args.only is not None:
        jobs = {k: v for k, v in jobs.items() if any(o in k for o in args.only)}
    flat = [(k, label, data) for k, runs in jobs.items() for label, data in runs]
    groups: dict[str, list[dict]] = {k: [] for k in jobs}
    failed: list[dict] = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = pool.map(run, [f[1] for f in flat], [f[2] for f in flat])
        for (key, _, _), res in zip(flat, results, strict=True):
            print("run", json.dumps(res), flush=True)  # progress, and the numbers so far
            if "error" in res:
                failed.append(res)
                continue
            groups[key].append(res)
            if args.json is not None:  # after every run: a batch stopped early keeps its runs
                args.json.write_text(json.dumps({"groups": groups, "failed": failed}, indent=1))
    for res in failed:
        print(f"FAILED {res['label']}: {res['error']}")
    report({k: v for k, v in groups.items() if v}, args)


def report(groups: dict[str, list[dict]], args: argparse.Namespace) -> None:
    """The Markdown table, contact losses, wall times and figures of the runs in ``groups``."""
    rows = [(k, statistics(v), len(v)) for k, v in groups.items()]
    print(table(rows))
    for key, runs in groups.items():
        losses = sum(r["contact_losses"] for r in runs)
        if losses:
            print(f"{key}: {losses} contact-loss events over {len(runs)} runs")
    for key, runs in groups.items():
        walls = [r["wall_time_s"] for r in runs if "wall_time_s" in r]
        if walls:
            print(f"{key}: wall time per run {np.mean(walls):.1f} s (largest {max(walls):.1f})")
    if args.json is not None and args.from_json is None:
        old = json.loads(args.json.read_text()) if args.json.is_file() else {}
        args.json.write_text(json.dumps({"groups": groups, "failed": old.get("failed", [])},
                                        indent=1))  # fmt: skip
    if args.figures is not None:
        for path in figures(groups, args.figures):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
