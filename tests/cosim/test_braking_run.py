"""A braking run: the wheels follow the prescribed deceleration and the run completes."""

from __future__ import annotations

import tomllib
from pathlib import Path

import h5py
import numpy as np

from cosim.runner import run_scenario
from cosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[2]


def test_train_decelerating_over_the_span(tmp_path: Path) -> None:
    data = tomllib.loads((ROOT / "scenarios" / "quick.toml").read_text())
    v0, a, t_brake = 75.0, 5.0, 0.2
    data["motion"]["braking"] = {"deceleration": a, "from_time": t_brake}
    data["integrator"]["end_time"] = 0.8
    scenario = parse_scenario(data, "braking", base_dir=ROOT / "scenarios")
    out = run_scenario(scenario, tmp_path / "run", report=False)
    assert out.error is None, out.error
    with h5py.File(out.results) as f:
        t = f["time"][()]
        front = f["contact/position"][:, 0] + f["wheels/offset"][0]
        forces = f["contact/force"][()]
    # closed form: x = x0 + v0 t before braking, then x_b + v0 tau - a tau^2 / 2
    x0 = data["motion"]["start_position"]
    tau = np.maximum(t - t_brake, 0.0)
    expected = x0 + v0 * np.minimum(t, t_brake) + v0 * tau - 0.5 * a * tau**2
    np.testing.assert_allclose(front, expected, rtol=0, atol=1e-9)
    assert np.all(np.isfinite(forces)) and np.all(forces >= 0.0)
