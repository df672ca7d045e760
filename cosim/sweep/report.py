"""The sweep report: ``sweep-report.md`` with figures, from a sweep table (Parquet).

- Envelope of the maximum deck acceleration against speed, per train (where ``vehicle.train``
  is an axis) and per observation point, with the EN 1990 Annex A2 limits (A2.4.4.2.1(4):
  3.5 m/s^2 ballasted track, 5 m/s^2 direct fastening) and, for the HSLM-A trains, the
  resonance speeds v_i = f0 D / i (EN 1991-2, 6.4.6.2: D the coach length of Table E.1, f0
  the bridge's first vertical bending frequency) annotated; for HSLM-B, v_i = f0 d / i (d the
  uniform spacing of its point forces, E.1(2)), drawn and listed in the text for each d the
  table's HSLM-B rows have (:func:`resonance_speeds`).
- The dynamic factor (max dynamic / max static displacement) against speed, where the runs
  have a static reference.
- The worst cases in a table; the spread (min-max band) over every axis other than speed and
  train, e.g. irregularity seeds.

The acceleration taken is the low-passed one (``output.lowpass_hz`` of the scenario) where the
table has it, else the unfiltered one: EN 1991-2, 6.4.6.4 considers frequencies up to
max(30 Hz, 1.5 f0, f3).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.moving_load import HSLM_A
from cosim.sweep.table import read_rows, table_metadata

LIMIT_BALLASTED = 3.5
"""m/s^2: EN 1990 Annex A2, A2.4.4.2.1(4), ballasted track."""
LIMIT_DIRECT_FASTENING = 5.0
"""m/s^2: EN 1990 Annex A2, A2.4.4.2.1(4), direct fastening."""
SPEED = "motion.speed"
TRAIN = "vehicle.train"
WORST = 10
HSLM_B = "HSLM-B"
HSLM_B_SPACING = ("hslm_b_spacing_m", "vehicle.hslm_b.spacing")
"""Where an HSLM-B row's force spacing d (m) is: the output column (:mod:`cosim.sweep.outputs`),
else an axis that varies it."""
ORDERS = (1, 2, 3)
"""The resonance orders i drawn and listed."""


@dataclass
class SweepSummary:
    """What the report (and ``cosim analyze`` on a table) says about a sweep table."""

    sweep: str
    rows: int
    ok: int
    failed: int
    points: list[str]
    worst: list[dict[str, Any]]
    envelope: dict[str, dict[str, list[list[float]]]]
    """point -> group -> [[speed km/h, max acceleration m/s^2], ...]."""

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _acc_column(rows: list[dict[str, Any]], point: str) -> str:
    filtered = f"{point}.acc_max_filtered"
    if any(_finite(r.get(filtered)) for r in rows):
        return filtered
    return f"{point}.acc_max"


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def _group(row: dict[str, Any]) -> str:
    """The row's train (where it is an axis); an HSLM-B train fixed by the base scenario is
    known by its outputs (:func:`cosim.sweep.outputs.train_outputs`); else ``"all"``."""
    if TRAIN in row:
        return str(row[TRAIN])
    return HSLM_B if _finite(row.get(HSLM_B_SPACING[0])) else "all"


def summarise_table(table: Path) -> SweepSummary:
    """Counts, the per-speed envelope per group and point, and the worst rows of a table."""
    rows = read_rows(table)
    meta = table_metadata(table) if table.is_file() else {}
    points = json.loads(meta.get("observation_points", "[]")) or sorted(
        {k.split(".acc_max")[0] for r in rows for k in r if k.endswith(".acc_max")}
    )
    ok = [r for r in rows if r.get("status") == "ok"]
    envelope: dict[str, dict[str, list[list[float]]]] = {}
    worst_rows: list[tuple[float, dict[str, Any]]] = []
    for point in points:
        col = _acc_column(ok, point)
        per_group: dict[str, dict[float, float]] = {}
        for r in ok:
            if not _finite(r.get(col)) or SPEED not in r:
                continue
            v = round(float(r[SPEED]) * 3.6, 6)
            g = per_group.setdefault(_group(r), {})
            g[v] = max(g.get(v, -math.inf), float(r[col]))
            worst_rows.append((float(r[col]), {"point": point, "column": col, "row": r}))
        envelope[point] = {g: sorted([k, v] for k, v in d.items()) for g, d in per_group.items()}
    worst_rows.sort(key=lambda t: -t[0])
    worst = []
    for value, item in worst_rows[:WORST]:
        r = item["row"]
        worst.append(
            {
                "observation": item["point"],
                "acceleration_m_s2": value,
                "axes": {k: r[k] for k in r if _is_axis(k)},
                "key": r["key"],
            }
        )
    return SweepSummary(
        meta.get("sweep", table.stem), len(rows), len(ok), len(rows) - len(ok), points,
        worst, envelope,
    )  # fmt: skip


def _is_axis(column: str) -> bool:
    if column in ("point", "key", "status", "message", "wall_time_s", "cpu_time_s"):
        return False
    from cosim.sweep.outputs import unit_of

    return unit_of(column) is None


def write_sweep_report(table: Path, out_dir: Path) -> Path:
    """Write ``sweep-report.md`` and its figures (``figures/``) into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarise_table(table)
    rows = [r for r in read_rows(table) if r.get("status") == "ok"]
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    f0 = _first_bending(rows)
    lines = [
        f"# Sweep report: {summary.sweep}",
        "",
        f"{summary.rows} points in the table: {summary.ok} ok, {summary.failed} failed. "
        f"Table: `{table.name}`.",
        "",
    ]
    if f0 is not None:
        lines += [f"First vertical bending frequency of the bridge model f0 = {f0:.3f} Hz.", ""]
        lines += _hslm_b_lines(rows, f0)
    spread_axes = _spread_axes(rows)
    for point in summary.points:
        col = _acc_column(rows, point)
        fig, ax = plt.subplots(figsize=(9, 5))
        for group, pts in sorted(summary.envelope.get(point, {}).items(), key=natural_key):
            if not pts:
                continue
            v, a = np.array(pts).T
            (line,) = ax.plot(v, a, lw=1.0, label=group)
            if spread_axes:
                lo = _per_speed(rows, group, col, min)
                ax.fill_between(v, [lo.get(x, np.nan) for x in v], a, color=line.get_color(),
                                alpha=0.2, lw=0)  # fmt: skip
            for label, i, vi in resonance_speeds(group, rows, f0):
                if v.min() <= vi <= v.max():
                    ax.axvline(vi, color=line.get_color(), ls=":", lw=0.7)
                    ax.annotate(f"{label} i={i}", (vi, ax.get_ylim()[1]), fontsize=6,
                                rotation=90, va="top", ha="right")  # fmt: skip
        ax.axhline(LIMIT_BALLASTED, color="r", ls="--", lw=1, label="3.5 m/s² ballasted")
        ax.axhline(
            LIMIT_DIRECT_FASTENING, color="k", ls="--", lw=1, label="5 m/s² direct fastening"
        )
        kind = "low-passed" if col.endswith("_filtered") else "unfiltered"
        ax.set(xlabel="speed (km/h)", ylabel=f"max |acceleration| (m/s², {kind})",
               title=f"{point}: envelope of the maximum deck acceleration")  # fmt: skip
        ax.legend(fontsize=7, ncol=2, loc="upper left")
        fig.tight_layout()
        name = f"envelope_{point}.png"
        fig.savefig(fig_dir / name, dpi=110)
        plt.close(fig)
        over = (
            f"the {', '.join(spread_axes)} axes (band: min to max)" if spread_axes else "the table"
        )
        lines += [
            f"## {point}: maximum deck acceleration vs speed",
            "",
            f"Envelope over {over} ({kind}); dashed: EN 1990 A2.4.4.2.1(4) limits; "
            "dotted: resonance speeds v_i = f0 D / i (EN 1991-2, 6.4.6.2)"
            + ("; HSLM-B: v_i = f0 d / i." if _spacings(rows) else "."),
            "",
            f"![envelope {point}](figures/{name})",
            "",
        ]
        daf = f"{point}.dynamic_factor"
        if any(_finite(r.get(daf)) for r in rows):
            fig, ax = plt.subplots(figsize=(9, 4))
            for group in sorted({_group(r) for r in rows}, key=natural_key):
                env = _per_speed(rows, group, daf, max)
                if env:
                    v = sorted(env)
                    ax.plot(v, [env[x] for x in v], lw=1.0, label=group)
            ax.set(xlabel="speed (km/h)", ylabel="dynamic factor (max dyn. / max static disp.)",
                   title=f"{point}: dynamic factor")  # fmt: skip
            ax.legend(fontsize=7, ncol=2)
            fig.tight_layout()
            name = f"dynamic_factor_{point}.png"
            fig.savefig(fig_dir / name, dpi=110)
            plt.close(fig)
            lines += [f"![dynamic factor {point}](figures/{name})", ""]
    lines += [
        "## Worst cases",
        "",
        "| observation | max acceleration (m/s²) | vs 3.5 / 5 m/s² | axes |",
        "|---|---|---|---|",
    ]
    for w in summary.worst:
        a = w["acceleration_m_s2"]
        verdict = "exceeds both" if a > 5 else ("exceeds 3.5" if a > 3.5 else "within")
        axes = ", ".join(f"{k} = {_fmt(v)}" for k, v in w["axes"].items())
        lines.append(f"| {w['observation']} | {a:.3f} | {verdict} | {axes} |")
    failed = [r for r in read_rows(table) if r.get("status") != "ok"]
    if failed:
        lines += ["", "## Failed points", ""]
        lines += [f"- point {r['point']}: {r.get('message', '')}" for r in failed[:50]]
    path = out_dir / "sweep-report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def resonance_speeds(
    group: str, rows: list[dict[str, Any]], f0: float | None
) -> list[tuple[str, int, float]]:
    """``(label, i, v_i in km/h)`` for i in :data:`ORDERS`: the speeds at which a train's
    regular spacing s excites the bridge's first bending mode (f0, Hz) once every i periods,
    v_i = f0 s / i (EN 1991-2, 6.4.6.2): s the coach length D of an HSLM-A train (Table E.1),
    or, for HSLM-B, the spacing d of its point forces (E.1(2)), one set per d in the group's
    rows. Empty for other trains, or without one f0 for the table."""
    if f0 is None:
        return []
    if group in HSLM_A:
        lengths = [(group, HSLM_A[group][1])]
    elif group == HSLM_B:
        lengths = [(f"{group} d={d:g} m", d) for d in _spacings(rows)]
    else:
        return []
    return [(label, i, f0 * s / i * 3.6) for label, s in lengths for i in ORDERS]


def _spacings(rows: list[dict[str, Any]]) -> list[float]:
    """The distinct force spacings d (m) of the HSLM-B rows, ascending."""
    out: set[float] = set()
    for r in rows:
        if _group(r) != HSLM_B:
            continue
        d = next((r[c] for c in HSLM_B_SPACING if _finite(r.get(c))), None)
        if d is not None:
            out.add(float(d))
    return sorted(out)


def _hslm_b_lines(rows: list[dict[str, Any]], f0: float) -> list[str]:
    """The report's list of the HSLM-B resonance speeds, one line per d, those outside the
    swept speeds marked (nothing without HSLM-B rows)."""
    by_label: dict[str, list[tuple[int, float]]] = {}
    for label, i, vi in resonance_speeds(HSLM_B, rows, f0):
        by_label.setdefault(label, []).append((i, vi))
    if not by_label:
        return []
    swept = [float(r[SPEED]) * 3.6 for r in rows if _group(r) == HSLM_B and _finite(r.get(SPEED))]
    lo, hi = (round(min(swept), 6), round(max(swept), 6)) if swept else (-math.inf, math.inf)
    span = f"; swept: {lo:g} to {hi:g} km/h" if swept else ""
    lines = [
        "Resonance speeds of HSLM-B, v_i = f0 d / i (EN 1991-2, 6.4.6.2; d the spacing of its "
        f"point forces, E.1(2)){span}:",
        "",
    ]
    for label, speeds in by_label.items():
        text = ", ".join(f"i = {i}: {vi:.1f} km/h" + ("" if lo <= vi <= hi else " (outside)")
                         for i, vi in speeds)  # fmt: skip
        lines.append(f"- {label}: {text}")
    return [*lines, ""]


def natural_key(item: object) -> list:
    """Sort key putting HSLM-A2 before HSLM-A10 (numbers compared as numbers)."""
    text = item[0] if isinstance(item, tuple) else str(item)
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def _fmt(v: object) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _first_bending(rows: list[dict[str, Any]]) -> float | None:
    values = {round(float(r["first_vertical_bending_hz"]), 9) for r in rows
              if _finite(r.get("first_vertical_bending_hz"))}  # fmt: skip
    return next(iter(values)) if len(values) == 1 else None


def _spread_axes(rows: list[dict[str, Any]]) -> list[str]:
    """Axes other than speed and train (in SI, by path) that take several values."""
    names = {k for r in rows for k in r if _is_axis(k) and "[" not in k} - {SPEED, TRAIN}
    return sorted(n for n in names if len({json.dumps(r.get(n), default=str) for r in rows}) > 1)


def _per_speed(rows: list[dict[str, Any]], group: str, col: str, how: Any) -> dict[float, float]:
    out: dict[float, float] = {}
    for r in rows:
        if _group(r) != group or not _finite(r.get(col)) or SPEED not in r:
            continue
        v = round(float(r[SPEED]) * 3.6, 6)
        out[v] = how(out[v], float(r[col])) if v in out else float(r[col])
    return out
