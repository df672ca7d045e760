"""run_with_ros: simulation and recorder processes, recorded samples equal the source's."""

from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from ros_nodes.source import Sample, SineSource
from tests.ros_nodes.conftest import requires_rclpy

pytestmark = requires_rclpy

DT = 1e-3
N = 1500
COMPONENTS = {"point-1": [(0.8, 17.306)], "point-2": [(0.5, 30.0), (0.2, 3.0, 0.5)]}


class CrashingSource(SineSource):
    """Raises after ``crash_after`` samples (a failing master run)."""

    def __init__(self, crash_after: int, **kwargs: object) -> None:
        super().__init__(**kwargs)
        self.crash_after = crash_after

    def __iter__(self) -> Iterator[Sample]:
        for i, sample in enumerate(super().__iter__()):
            if i == self.crash_after:
                raise RuntimeError("solver diverged")
            yield sample


def test_recorded_accelerations_equal_source_and_clock_is_simulated_time(
    tmp_path: Path,
) -> None:
    from ros_nodes.launch import run_with_ros
    from ros_nodes.reader import iter_raw, read_imu, read_topics
    from ros_nodes.sensor import STANDARD_GRAVITY

    factory = functools.partial(SineSource, COMPONENTS, dt=DT, n_steps=N, car_indices=[3],
                                diagnostics=True)
    path = tmp_path / "run.mcap"
    result = run_with_ros(factory, path)
    assert result.simulation.steps == N

    counts = {t.topic: t.message_count for t in read_topics(path)}
    assert counts == {"/clock": N, "/bridge/point_1/imu": N, "/bridge/point_2/imu": N,
                      "/train/car3/imu": N, "/diagnostics": N}
    source = factory()
    t_expected = [s.t for s in source]
    stamps_expected = np.array([round(t * 1e9) for t in t_expected], dtype=np.int64)
    series = read_imu(path)
    for name, topic in (("point-1", "/bridge/point_1/imu"), ("point-2", "/bridge/point_2/imu")):
        s = series[topic]
        np.testing.assert_array_equal(s.stamp_ns, stamps_expected)
        expected = np.array([source.vertical(name, t) for t in t_expected])
        # ideal sensor: z = a + g0, one float64 rounding (REP-145 gravity convention)
        np.testing.assert_allclose(s.acc[:, 2] - STANDARD_GRAVITY, expected, rtol=0,
                                   atol=np.spacing(16.0))
        assert np.all(s.acc[:, :2] == 0.0)
        assert s.frame_id == name.replace("-", "_") + "_imu"

    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    clock_ns = [
        (lambda c: c.clock.sec * 1_000_000_000 + c.clock.nanosec)(deserialize_message(m.data,
                                                                                      Clock))
        for m in iter_raw(path, ["/clock"])
    ]
    assert np.all(np.diff(clock_ns) > 0)
    np.testing.assert_array_equal(clock_ns, stamps_expected)


def test_simulation_crash_leaves_closed_mcap(tmp_path: Path) -> None:
    from ros_nodes.errors import LaunchError
    from ros_nodes.launch import run_with_ros
    from ros_nodes.reader import read_imu

    crash_after = 400
    factory = functools.partial(CrashingSource, crash_after, components=COMPONENTS, dt=DT,
                                n_steps=N)
    path = tmp_path / "crash.mcap"
    with pytest.raises(LaunchError, match=r"simulation process exited with code 1; .*crash\.mcap"):
        run_with_ros(factory, path)
    series = read_imu(path)  # summary present, file closed
    stamps = series["/bridge/point_1/imu"].stamp_ns
    assert len(stamps) <= crash_after
    np.testing.assert_array_equal(stamps, [round((i + 1) * DT * 1e9) for i in range(len(stamps))])


def test_existing_run_file_is_refused(tmp_path: Path) -> None:
    from ros_nodes.errors import RecordingError
    from ros_nodes.launch import run_with_ros

    path = tmp_path / "run.mcap"
    path.write_bytes(b"")
    with pytest.raises(RecordingError, match=r"run\.mcap: file exists"):
        run_with_ros(functools.partial(SineSource, COMPONENTS, dt=DT, n_steps=3), path)


def test_sample_record_shape() -> None:
    s = next(iter(SineSource(COMPONENTS, dt=DT, n_steps=1)))
    assert isinstance(s, Sample)
    assert s.t == DT
    assert set(s.points) == set(COMPONENTS)
