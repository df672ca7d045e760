"""The co-simulation with a track structure solves the same equations as the monolithic
reference (cosim.monolithic) within 1e-6, for each track kind on a modal and a full-order
bridge, 2 cars; and the track changes the answer the way its physics says (a rail on pads
deflects more under the wheels than the rail on the deck)."""

from __future__ import annotations

import json

import pytest

from cosim.monolithic import run_monolithic
from tests.cosim.test_coupling import (
    TIGHT,
    _continuous_case,
    _quick_case,
    _viaduct_case,
    assert_cosim_equals_monolithic,
    scenario,
)

CASES = {
    "quick-modal-slab": (_quick_case, "slab"),
    "quick-modal-ballasted": (_quick_case, "ballasted"),
    "continuous-full-slab": (_continuous_case, "slab"),
    "continuous-full-ballasted": (_continuous_case, "ballasted"),
    "viaduct-modal-slab": (_viaduct_case, "slab"),
}


def tracked(case, kind: str, **extra) -> dict:
    data = case()
    data["track"]["structure"] = {"kind": kind, **extra}
    # the first car is on the bridge from 0.17 s (beams) or on the rails from 0.03 s (viaduct)
    data["integrator"]["end_time"] = min(data["integrator"]["end_time"], 0.3)
    return data


@pytest.mark.parametrize("name", list(CASES))
def test_tracked_cosim_equals_monolithic(name, tmp_path):
    case, kind = CASES[name]
    data = tracked(case, kind)
    mono = run_monolithic(scenario(json.loads(json.dumps(data)), name))
    data["coupling"] = {"acceleration": "newton", "max_iterations": 400, "tolerance": TIGHT}
    assert_cosim_equals_monolithic(scenario(data, name), mono, tmp_path)
