"""`cosim run --ros`: the run publishes on ROS 2, a recorder process writes run.mcap, and the
recording agrees with the results file and the report (ideal sensors: the same numbers)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("rclpy", reason="ROS 2 (rclpy) is not installed")

from cosim.cli import main
from ros_nodes.reader import read_imu

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ros_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("ros_run")
    text = (ROOT / "scenarios" / "quick.toml").read_text()
    data = tomllib.loads(text)
    assert data["integrator"]["end_time"] == "auto"
    text = text.replace('end_time = "auto"', "end_time = 0.6")
    scenario = tmp / "quick-ros.toml"
    scenario.write_text(text)
    out = tmp / "run"
    assert main(["run", str(scenario), "--ros", "--out", str(out), "--json", "--quiet"]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_run_writes_results_report_and_mcap(ros_run: tuple[Path, dict]) -> None:
    out, summary = ros_run
    for name in ("results.h5", "report.md", "summary.json", "run.mcap"):
        assert (out / name).is_file(), name
    assert summary["status"] == "completed"


def test_recorded_accelerations_equal_the_results_file(ros_run: tuple[Path, dict]) -> None:
    out, _summary = ros_run
    streams = read_imu(out / "run.mcap")
    with h5py.File(out / "results.h5") as f:
        t = f["time"][1:]
        for name in ("midspan", "quarter"):
            stream = streams[f"/bridge/{name}/imu"]
            # ideal sensor: every solver step, stamped with the simulated time, +g0 on z
            np.testing.assert_allclose(stream.stamp_ns * 1e-9, t, rtol=0, atol=1e-9)
            expected = f[f"observation/{name}/acceleration"][1:]
            np.testing.assert_allclose(stream.acc[:, 2] - 9.80665, expected, rtol=0, atol=1e-9)


def test_analyze_gives_the_report_figures(
    ros_run: tuple[Path, dict], capsys: pytest.CaptureFixture[str]
) -> None:
    out, summary = ros_run
    capsys.readouterr()
    assert main(["analyze", str(out / "run.mcap"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for name, point in summary["points"].items():
        sensor = result["sensors"][f"/bridge/{name}/imu"]
        assert sensor["max_abs_gal"][2] == pytest.approx(point["max_abs_gal"], rel=1e-9)
        assert sensor["rms_gal"][2] == pytest.approx(point["rms_gal"], rel=1e-9)
