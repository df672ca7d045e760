"""The track structure and irregularity band in the scenario, and observation placement.

- the scenario's track-structure defaults are those of bridge_solver.models.track (whose
  docstring holds the sources), so the two cannot drift apart;
- EN 13848-1:2019 / EN 13848-5:2017 wavelength bands: D1 3-25 m, D2 25-70 m, D3 70-150 m
  (longitudinal level); a band and explicit wavelengths together are refused naming the field;
- the reference design's girder tip at x = 25 m (block 2's entry tip, pinned to block 1's
  exit tip at x = 24 m, translations tied) is observed where named and moves as the pin's DOF.
"""

from __future__ import annotations

import dataclasses
import logging
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from bridge_solver.models.track import BallastSpec, SlabSpec, TrackSpec
from cosim.bridge_factory import build_bridge, track_spec
from cosim.errors import ScenarioError
from cosim.runner import run_scenario
from cosim.scenario import BallastLayer, SlabLayer, parse_scenario
from cosim.track.psd import EN13848_BANDS

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def load(name: str) -> dict:
    return tomllib.loads((SCENARIOS / name).read_text())


def test_structure_defaults_equal_the_track_models():
    for layer, spec in ((SlabLayer(), SlabSpec()), (BallastLayer(), BallastSpec())):
        assert layer.model_dump() == dataclasses.asdict(spec)
    data = load("quick.toml")
    for kind in ("slab", "ballasted"):
        data["track"]["structure"] = {"kind": kind}
        got = track_spec(parse_scenario(data, "t", base_dir=SCENARIOS))
        assert got == TrackSpec(kind=kind, rail_EI=2.1e11 * 3.09e-5)
    data["track"]["structure"] = {"kind": "direct"}
    assert track_spec(parse_scenario(data, "t", base_dir=SCENARIOS)) is None


def test_slab_panels_must_carry_whole_fastener_spacings():
    data = load("quick.toml")
    data["track"]["structure"] = {"kind": "slab", "fastener_spacing": 0.6}
    with pytest.raises(ScenarioError, match=r"track\.structure"):
        parse_scenario(data, "t", base_dir=SCENARIOS)


def test_en13848_bands():
    # EN 13848-1:2019: D1 3 m < lambda <= 25 m, D2 25-70 m, D3 70-150 m (longitudinal level)
    assert EN13848_BANDS["D1"] == (3.0, 25.0)
    assert EN13848_BANDS["D2"] == (25.0, 70.0)
    assert EN13848_BANDS["D3"] == (70.0, 150.0)
    # the reference case's irregularity is the D1+D2 band (issue 13)
    data = load("shinkansen-viaduct.toml")
    irr = data["track"]["irregularity"]
    assert irr["band"] == "D1+D2" and "wavelength_min" not in irr
    scenario = parse_scenario(data, "t", base_dir=SCENARIOS)
    assert scenario.track.irregularity.wavelengths == (3.0, 70.0)
    assert scenario.track.irregularity.band_label == "EN 13848 D1+D2, 3-70 m"
    irr["wavelength_min"] = 1.0
    with pytest.raises(ScenarioError, match="band"):
        parse_scenario(data, "t", base_dir=SCENARIOS)


def test_results_name_the_track_and_band(tmp_path):
    data = load("quick.toml")
    data["integrator"]["end_time"] = 0.05
    data["track"]["irregularity"] = {"kind": "psd", "spectrum": "german-low", "band": "D1"}
    outcome = run_scenario(parse_scenario(data, "t", base_dir=SCENARIOS), tmp_path, report=False)
    assert outcome.error is None
    with h5py.File(outcome.results) as f:
        assert f.attrs["irregularity_band"] == "EN 13848 D1, 3-25 m"
        assert f.attrs["track_structure"] == "direct"


def test_pinned_tip_is_observed_where_named_and_a_misplaced_point_is_reported(caplog):
    data = load("shinkansen-viaduct.toml")
    data["observation"] = [
        {"name": "tip-1-joint", "x": 24.0, "y": 3.5},
        {"name": "tip-2-entry", "x": 25.0, "y": 3.5},
        {"name": "beyond-parapet", "x": 12.0, "y": 9.0},
    ]
    with caplog.at_level(logging.WARNING, logger="cosim.bridge_factory"):
        model = build_bridge(parse_scenario(data, "t", base_dir=SCENARIOS))
    joint, entry, off = model.observation_points
    assert (entry.x, entry.y) == (25.0, 3.5)
    assert entry.w_dof == joint.w_dof  # the pin ties the tips' translations
    assert not any("tip-2-entry" in r.message for r in caplog.records)
    assert any("beyond-parapet" in r.message and "away" in r.message for r in caplog.records)
    assert np.hypot(off.x - 12.0, off.y - 9.0) > 1.0


def test_slab_reference_scenario_writes_out_the_sourced_defaults():
    # scenarios/shinkansen-viaduct.toml: the reference case on the slab track with every track
    # value given (with its source in the file); they are the models' defaults, and nothing
    # but the track (structure, irregularity band) differs from the direct rail's case
    slab = parse_scenario(load("shinkansen-viaduct.toml"), "t", base_dir=SCENARIOS)
    ref = parse_scenario(load("shinkansen-viaduct-direct.toml"), "t", base_dir=SCENARIOS)
    assert slab.track.structure.kind == "slab" and ref.track.structure.kind == "direct"
    given, default = track_spec(slab), TrackSpec(kind="slab", rail_EI=2.1e11 * 3.09e-5)
    assert (given.spacing, given.pad_k, given.pad_c) == (
        default.spacing, default.pad_k, default.pad_c)  # fmt: skip
    unset = {"fastener_spacing": None, "pad_stiffness": None, "pad_damping": None}
    assert dataclasses.replace(given, **unset) == default
    assert slab.model_copy(update={"name": ref.name, "description": ref.description,
                                   "track": ref.track}) == ref  # fmt: skip


def test_static_start_on_the_bridge_with_a_track_is_refused_naming_the_field(tmp_path):
    from cosim.errors import NotImplementedYetError

    data = load("quick.toml")
    data["track"]["structure"] = {"kind": "slab"}
    data["motion"]["start_position"] = 6.0  # the first axles stand on the span
    data["integrator"]["end_time"] = 0.01
    scenario = parse_scenario(data, "t", base_dir=SCENARIOS)
    with pytest.raises(NotImplementedYetError, match=r"track\.structure\.kind = 'slab'"):
        run_scenario(scenario, tmp_path, report=False)
