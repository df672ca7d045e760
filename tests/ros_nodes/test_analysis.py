"""Analysis: max/RMS of a sine in Gal (closed form), gravity removal, gaps, PSD peak, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ros_nodes.analysis import AnalysisOptions, sensor_stats, topic_stats
from ros_nodes.reader import ImuSeries
from ros_nodes.sensor import STANDARD_GRAVITY

A, F, FS, T = 0.35, 10.0, 1000.0, 4.0  # m/s^2, Hz, Hz, s (an integer number of periods)


def _sine_series() -> ImuSeries:
    n = int(FS * T)
    stamps = np.arange(n, dtype=np.int64) * 1_000_000
    t = stamps * 1e-9
    acc = np.zeros((n, 3))
    acc[:, 2] = STANDARD_GRAVITY + A * np.sin(2 * math.pi * F * t)
    return ImuSeries("/bridge/p/imu", "p_imu", stamps, stamps.copy(), acc, np.zeros((n, 3)))


def test_max_and_rms_of_sine_in_gal() -> None:
    stats, _ = sensor_stats(_sine_series(), AnalysisOptions())
    # closed form: max = A, RMS = A / sqrt(2) over whole periods; 1 Gal = 0.01 m/s^2
    assert stats.max_abs_gal[2] == pytest.approx(A / 0.01, rel=1e-12)
    assert stats.rms_gal[2] == pytest.approx(A / math.sqrt(2) / 0.01, rel=1e-12)
    assert stats.rms_window == "whole record"
    # Welch bins are fs / nperseg wide: the peak lies within one bin of F
    assert abs(stats.psd_peaks_z[0]["frequency_hz"] - F) <= FS / 2048


def test_running_rms_window_of_whole_periods_equals_closed_form() -> None:
    stats, _ = sensor_stats(_sine_series(), AnalysisOptions(rms_window_s=0.5))
    assert stats.rms_gal[2] == pytest.approx(A / math.sqrt(2) / 0.01, rel=1e-9)


def test_gaps_and_missing_estimate() -> None:
    stamps = np.delete(np.arange(100, dtype=np.int64) * 1_000_000, [10, 11, 50])
    s = topic_stats("/x", stamps)
    assert (s.count, s.gaps, s.missing_estimate) == (97, 2, 3)
    assert s.max_gap_s == pytest.approx(3e-3)


@pytest.mark.skipif(not __import__("importlib").util.find_spec("rclpy"),
                    reason="rclpy (ROS 2 Jazzy from PyPI) is not importable")
def test_cli_analyze_json_on_written_mcap(tmp_path: Path) -> None:
    from click.testing import CliRunner
    from rclpy.serialization import serialize_message

    from cosim.commands.ros import analyze_cmd
    from ros_nodes import messages
    from ros_nodes.mcap_writer import Ros2McapWriter

    series = _sine_series()
    path = tmp_path / "sine.mcap"
    with Ros2McapWriter(path) as w:
        ch = w.add_channel("/bridge/p/imu", "sensor_msgs/msg/Imu")
        for i, st in enumerate(series.stamp_ns):
            w.write(ch, serialize_message(messages.imu(int(st), "p_imu",
                                                       tuple(series.acc[i]), 0.0)), int(st))
    out = CliRunner().invoke(analyze_cmd, [str(path), "--json", "--lowpass", "40",
                                           "--plots", str(tmp_path / "png")])
    assert out.exit_code == 0, out.output
    summary = json.loads(out.stdout)
    z = summary["sensors"]["/bridge/p/imu"]
    assert z["max_abs_gal"][2] == pytest.approx(A / 0.01, rel=1e-12)
    assert z["rms_gal"][2] == pytest.approx(A / math.sqrt(2) / 0.01, rel=1e-12)
    assert (tmp_path / "png" / "bridge__p__imu.png").stat().st_size > 0
    bad = CliRunner().invoke(analyze_cmd, [str(path), "--parquet", str(tmp_path / "pq")])
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        assert bad.exit_code != 0
        assert "parquet export needs pyarrow" in bad.output
