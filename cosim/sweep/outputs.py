"""The outputs of one sweep point: a flat row of numbers from its run (SI units).

Per observation point ``<p>`` (from the run's summary, :func:`cosim.analysis.report.summarise`,
and its results file):

- ``<p>.acc_max``, ``<p>.acc_rms`` (m/s^2): largest |vertical acceleration| and its RMS over
  the record; ``<p>.acc_max_filtered``, ``<p>.acc_rms_filtered`` after the scenario's low-pass
  (``output.lowpass_hz``; NaN without one);
- ``<p>.disp_max`` (m): largest |vertical displacement|;
- ``<p>.disp_static_max`` (m) and ``<p>.dynamic_factor`` = disp_max / disp_static_max: the
  static reference is the static deflection under the same loads at the same positions
  (moving-load runs: the axle loads, written by the run; coupled runs: the train's static
  wheel loads at the recorded wheel positions, :func:`static_reference`).

Per run: ``load_reduction_max`` (largest (P0 - P) / P0 over the wheels), ``car_acc_max``
(largest |car-body acceleration|, m/s^2; NaN without car bodies), ``steps``,
``simulated_time_s``, ``first_vertical_bending_hz``.

Per HSLM-B run (:func:`train_outputs`): ``hslm_b_spacing_m`` and ``hslm_b_forces``, the d and
N of its point forces, which set its resonance speeds v_i = f0 d / i (the sweep report draws
them); a sweep whose base scenario fixes them has no axis column to read them from.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np

from cosim.scenario import MovingLoadVehicle, Scenario

GAL = 0.01
"""m/s^2 per Gal (the summary's unit)."""

UNITS = {
    "acc_max": "m/s^2",
    "acc_rms": "m/s^2",
    "acc_max_filtered": "m/s^2",
    "acc_rms_filtered": "m/s^2",
    "disp_max": "m",
    "disp_static_max": "m",
    "dynamic_factor": "1",
    "load_reduction_max": "1",
    "car_acc_max": "m/s^2",
    "steps": "1",
    "simulated_time_s": "s",
    "first_vertical_bending_hz": "Hz",
    "hslm_b_spacing_m": "m",
    "hslm_b_forces": "1",
    "wall_time_s": "s",
    "cpu_time_s": "s",
}


def _num(value: object) -> float:
    return float("nan") if value is None else float(value)  # type: ignore[arg-type]


def static_reference(scenario: Scenario, results: Path) -> dict[str, float]:
    """Largest |static displacement| per observation point under the train's static wheel
    loads at the wheel positions of every recorded step (K u = N^T f through the influence
    vectors of :mod:`cosim.coupling.prescribed`)."""
    from cosim.coupling.prescribed import bridge_and_influence, static_responses

    model, influence = bridge_and_influence(scenario)
    with h5py.File(results, "r") as f:
        x = f["contact/position"][()]
        rail = f["wheels/rail"][()].astype(np.int64)
        loads = f["wheels/static_load"][()]
    static = static_responses(model, x, rail, -loads, influence)
    return {p.name: float(np.abs(static[:, j]).max(initial=0.0))
            for j, p in enumerate(model.observation_points)}  # fmt: skip


def point_outputs(
    summary: dict,
    results: Path,
    points: tuple[str, ...] = (),
    static_max: dict[str, float] | None = None,
) -> dict[str, float]:
    """The row of outputs of one run (see the module docstring); ``points``: which observation
    points (empty: all); ``static_max``: the static reference of a run that does not write
    one (:func:`static_reference`)."""
    row: dict[str, float] = {}
    names = list(points) or list(summary["points"])
    with h5py.File(results, "r") as f:
        for name in names:
            p = summary["points"][name]
            row[f"{name}.acc_max"] = p["max_abs_gal"] * GAL
            row[f"{name}.acc_rms"] = p["rms_gal"] * GAL
            row[f"{name}.acc_max_filtered"] = _num(p["max_abs_gal_filtered"]) * GAL
            row[f"{name}.acc_rms_filtered"] = _num(p["rms_gal_filtered"]) * GAL
            g = f[f"observation/{name}"]
            disp = g["displacement"][()]
            row[f"{name}.disp_max"] = float(np.abs(disp).max(initial=0.0))
            static = math.nan
            if "static_displacement" in g:
                static = float(np.abs(g["static_displacement"][()]).max(initial=0.0))
            elif static_max is not None and name in static_max:
                static = static_max[name]
            if math.isfinite(static):
                row[f"{name}.disp_static_max"] = static
                row[f"{name}.dynamic_factor"] = (
                    row[f"{name}.disp_max"] / static if static > 0 else math.nan
                )
            else:
                row[f"{name}.disp_static_max"] = math.nan
                row[f"{name}.dynamic_factor"] = math.nan
        car = f["vehicle/car_acceleration"][()]
        row["car_acc_max"] = (
            float(np.nanmax(np.abs(car))) if car.size and np.isfinite(car).any() else math.nan
        )
    row["load_reduction_max"] = float(summary["max_load_reduction"])
    row["steps"] = float(summary["steps"])
    row["simulated_time_s"] = float(summary["simulated_time_s"])
    row["first_vertical_bending_hz"] = _num(summary.get("first_vertical_bending_hz"))
    return row


def train_outputs(scenario: Scenario) -> dict[str, float]:
    """The train's own figures a row needs beyond the run's outputs: for HSLM-B, the spacing d
    (m) and number N of its point forces; nothing for any other train."""
    v = scenario.vehicle
    if not isinstance(v, MovingLoadVehicle) or v.hslm_b is None:
        return {}
    return {"hslm_b_spacing_m": float(v.hslm_b.spacing), "hslm_b_forces": float(v.hslm_b.forces)}


def unit_of(column: str) -> str | None:
    """The unit of an output column, or None for a column that is not an output."""
    return UNITS.get(column.rsplit(".", 1)[-1])
