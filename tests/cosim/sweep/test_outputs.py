"""The static reference of a coupled run (the dynamic factor's denominator) against beam
theory: a simply supported span under point loads P_i at distances a_i from the nearer
support, midspan deflection sum_i P_i a_i (3 L^2 - 4 a_i^2) / (48 EI) (Roark, simply
supported beam, point load; superposed). Hermite beam elements are nodally exact for point
loads, and midspan is a node of scenarios/quick.toml."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from cosim.scenario import load_scenario
from cosim.sweep.engine import PointTask, run_point
from cosim.sweep.outputs import static_reference

QUICK = Path(__file__).parents[3] / "scenarios" / "quick.toml"


def test_coupled_static_reference_is_beam_theory(tmp_path: Path) -> None:
    scenario = load_scenario(QUICK)
    from cosim.runner import run_scenario

    outcome = run_scenario(scenario, tmp_path / "run", report=False)
    b = scenario.bridge
    with h5py.File(outcome.results, "r") as f:
        x = f["contact/position"][()]
        loads = f["wheels/static_load"][()]
    a = np.minimum(x, b.span - x)
    on = (x >= 0) & (x <= b.span)
    exact = np.where(on, loads * a * (3 * b.span**2 - 4 * a**2) / (48 * b.EI), 0.0).sum(axis=1)
    static = static_reference(scenario, outcome.results)
    assert static["midspan"] == pytest.approx(exact.max(), rel=1e-6)


def test_coupled_point_has_a_dynamic_factor(tmp_path: Path) -> None:
    scenario = load_scenario(QUICK)
    row = run_point(PointTask("k", scenario, ("midspan",), "none", str(tmp_path)))
    assert row["status"] == "ok"
    assert row["midspan.dynamic_factor"] == pytest.approx(
        row["midspan.disp_max"] / row["midspan.disp_static_max"]
    )
    assert row["car_acc_max"] > 0 and row["midspan.disp_static_max"] > 0


def test_hslm_b_point_records_d_and_n_and_the_report_finds_them(tmp_path: Path) -> None:
    # A real HSLM-B point whose train is fixed by its scenario (no train or spacing axis):
    # its row alone must carry d, so that the report can draw v_i = f0 d / i.
    from cosim.scenario import parse_scenario
    from cosim.sweep.report import resonance_speeds, summarise_table
    from cosim.sweep.table import sweep_metadata, write_table
    from tests.cosim.sweep.test_moving_load_train import HSLM_B_CASE, _hslm_b_scenario

    data = _hslm_b_scenario(tmp_path, 40.0, **{"integrator.free_vibration_time": 0.05})
    scenario = parse_scenario(data, "test", base_dir=tmp_path)
    row = run_point(PointTask("k", scenario, ("mid",), "none", str(tmp_path)))
    assert row["status"] == "ok"
    assert row["hslm_b_spacing_m"] == HSLM_B_CASE["spacing"]
    assert row["hslm_b_forces"] == HSLM_B_CASE["forces"]
    row.update(point=0, **{"motion.speed": 40.0})
    table = tmp_path / "t.parquet"
    write_table(table, [row], sweep_metadata("b", [], ["mid"]))
    assert list(summarise_table(table).envelope["mid"]) == ["HSLM-B"]
    f0 = row["first_vertical_bending_hz"]
    speeds = resonance_speeds("HSLM-B", [row], f0)
    assert [v for _, _, v in speeds] == pytest.approx([f0 * 3.0 / i * 3.6 for i in (1, 2, 3)])


def test_other_trains_record_no_hslm_b_figures(tmp_path: Path) -> None:
    from cosim.sweep.outputs import train_outputs

    assert train_outputs(load_scenario(QUICK)) == {}
