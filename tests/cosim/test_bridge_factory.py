"""Scenario -> bridge model and stepper."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.bridge_factory import build_bridge, build_stepper, rayleigh_frequencies
from cosim.errors import ScenarioError
from cosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[2]


def _quick(**bridge) -> object:
    data = tomllib.loads((ROOT / "scenarios" / "quick.toml").read_text())
    data["bridge"].update(bridge)
    return parse_scenario(data, "quick", base_dir=ROOT / "scenarios")


def test_full_order_rayleigh_defaults_to_first_mode_and_cutoff() -> None:
    s = _quick(solver="full")
    model = build_bridge(s)
    f1, f2 = rayleigh_frequencies(s, model)
    # simply supported span: f1 = (pi / (2 L^2)) sqrt(EI / m), Euler-Bernoulli closed form
    assert f1 == pytest.approx(np.pi / (2 * 24.0**2) * np.sqrt(5.0e10 / 1.5e4), rel=2e-3)
    assert f2 == s.bridge.modes.cutoff_hz
    stepper = build_stepper(s, model, s.integrator)
    assert stepper.dt == s.integrator.dt


def test_given_rayleigh_frequencies_are_used_and_a_cutoff_below_mode_1_is_refused() -> None:
    s = _quick(solver="full", rayleigh_frequencies_hz=[2.0, 30.0])
    assert rayleigh_frequencies(s, build_bridge(s)) == (2.0, 30.0)
    s = _quick(solver="full", modes={"cutoff_hz": 1.0})
    with pytest.raises(ScenarioError, match=r"bridge\.modes\.cutoff_hz: = 1\.0: must exceed"):
        rayleigh_frequencies(s, build_bridge(s))
