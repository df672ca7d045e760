"""Recorder process: N messages in = N messages out, identical bytes, readable by two readers."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.ros_nodes.conftest import requires_rclpy

pytestmark = requires_rclpy

IMU_TOPIC = "/bridge/test_point/imu"
CLOCK_TOPIC = "/clock"


def _start_recorder(path: Path, *topics: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "ros_nodes.recorder", *topics, "-o", str(path), "--ready"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.strip() == b"READY", proc.stderr.read().decode() if proc.stderr else line
    return proc


def _stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    proc.wait(30)
    assert proc.returncode == 0, proc.stderr.read().decode() if proc.stderr else ""


class _Publisher:
    """Test-side node publishing Imu and Clock messages with distinct content."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu

        from ros_nodes.qos import lossless_qos

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("test_publisher", context=self.context, enable_rosout=False,
                         start_parameter_services=False)
        self.imu = self.node.create_publisher(Imu, IMU_TOPIC, lossless_qos())
        self.clock = self.node.create_publisher(Clock, CLOCK_TOPIC, lossless_qos())

    def wait_matched(self, *, clock: bool = True, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        pubs = [self.imu, self.clock] if clock else [self.imu]
        while any(p.get_subscription_count() < 1 for p in pubs):
            assert time.monotonic() < deadline, "recorder subscriptions did not match"
            time.sleep(0.01)

    def publish(self, i: int) -> tuple[bytes, bytes]:
        """Publish message pair i; return their serialized forms."""
        from rclpy.serialization import serialize_message

        from ros_nodes import messages

        t_ns = (i + 1) * 1_000_000
        imu = messages.imu(t_ns, "test_point_imu", (0.1 * i, -0.2 * i, 9.80665 + 1e-3 * i),
                           1e-6 * (i + 1))
        clk = messages.clock(t_ns)
        # the bytes published are the bytes returned: two serializations of one message may
        # differ in their CDR padding, which rmw leaves uninitialised
        imu_bytes, clk_bytes = serialize_message(imu), serialize_message(clk)
        self.clock.publish(clk_bytes)
        self.imu.publish(imu_bytes)
        return imu_bytes, clk_bytes

    def wait_acked(self, *, clock: bool = True) -> None:
        from rclpy.duration import Duration

        assert self.imu.wait_for_all_acked(Duration(seconds=30))
        if clock:
            assert self.clock.wait_for_all_acked(Duration(seconds=30))

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def test_n_messages_recorded_exactly_in_order_identical(tmp_path: Path, ros_domain: int) -> None:
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    path = tmp_path / "n.mcap"
    n = 300
    rec = _start_recorder(path, f"{IMU_TOPIC}:sensor_msgs/msg/Imu", CLOCK_TOPIC)
    pub = _Publisher()
    try:
        pub.wait_matched()
        sent = [pub.publish(i) for i in range(n)]
        pub.wait_acked()
    finally:
        pub.close()
        _stop(rec)

    with AnyReader([path]) as reader:
        by_topic: dict[str, list[bytes]] = {}
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, _, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append(raw)
        imus = [reader.deserialize(r, types[IMU_TOPIC]) for r in by_topic[IMU_TOPIC]]
    assert types == {IMU_TOPIC: "sensor_msgs/msg/Imu", CLOCK_TOPIC: "rosgraph_msgs/msg/Clock"}
    assert by_topic[IMU_TOPIC] == [s[0] for s in sent]  # exact count, order and bytes
    assert by_topic[CLOCK_TOPIC] == [s[1] for s in sent]
    assert [m.linear_acceleration.x for m in imus] == [0.1 * i for i in range(n)]

    decoded = list(read_ros2_messages(str(path), topics=[IMU_TOPIC]))
    assert len(decoded) == n
    assert [m.ros_msg.header.stamp.nanosec for m in decoded] == [
        (i + 1) * 1_000_000 for i in range(n)]
    assert [m.publish_time_ns for m in decoded] == [(i + 1) * 1_000_000 for i in range(n)]
    meta = decoded[0].channel.metadata
    assert meta["topic_type_hash"].startswith("RIHS01_")
    assert "reliability: reliable" in meta["offered_qos_profiles"]
    assert decoded[0].schema.encoding == "ros2msg"
    assert "MSG: std_msgs/Header" in decoded[0].schema.data.decode()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_run_leaves_readable_file_with_all_received(
    tmp_path: Path, ros_domain: int, signum: signal.Signals
) -> None:
    from mcap.reader import make_reader

    from ros_nodes.reader import read_imu, read_topics

    path = tmp_path / "stopped.mcap"
    rec = _start_recorder(path, f"{IMU_TOPIC}:sensor_msgs/msg/Imu")
    pub = _Publisher()
    acked = 200
    try:
        pub.wait_matched(clock=False)
        for i in range(acked):
            pub.publish(i)
        pub.wait_acked(clock=False)  # these 200 are received by the recorder's reader
        rec.send_signal(signum)  # stop while messages keep coming
        i = acked
        while rec.poll() is None and i < 5000:
            pub.publish(i)
            i += 1
        rec.wait(30)
    finally:
        pub.close()
    assert rec.returncode == 0
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None  # closed: summary written
    topics = {t.topic: t for t in read_topics(path)}
    got = read_imu(path)[IMU_TOPIC]
    assert topics[IMU_TOPIC].message_count == len(got.stamp_ns) >= acked
    # a gap-free prefix of what was published, in order
    assert list(got.stamp_ns) == [(k + 1) * 1_000_000 for k in range(len(got.stamp_ns))]


def test_existing_file_is_never_overwritten(tmp_path: Path) -> None:
    from ros_nodes.errors import RecordingError
    from ros_nodes.mcap_writer import Ros2McapWriter

    path = tmp_path / "exists.mcap"
    path.write_bytes(b"keep me")
    with pytest.raises(RecordingError, match=r"exists\.mcap: file exists, refusing to overwrite"):
        Ros2McapWriter(path)
    assert path.read_bytes() == b"keep me"


def _mixed_messages(n: int, seed: int) -> list[tuple[str, bytes, int]]:
    """(topic, CDR, log time) of n steps of /clock, an Imu and a /diagnostics message
    (different sizes, stamped and unstamped types, varying payload lengths)."""
    import random

    from ros_nodes import messages
    from ros_nodes.source import StepDiagnostics

    rng = random.Random(seed)
    imu_enc, clk_enc = messages.ImuEncoder("test_point_imu", 1e-6), messages.ClockEncoder()
    diag_enc = messages.DiagnosticsEncoder()
    t0 = 1_766_000_000_000_000_000
    out = []
    for i in range(n):
        t_ns = (i + 1) * 1_000_000
        diag = StepDiagnostics(rng.randint(1, 120), rng.random() * 10.0 ** -rng.randint(3, 12),
                               rng.randint(0, 2))  # fmt: skip
        out += [(CLOCK_TOPIC, clk_enc.encode(t_ns), t0 + 7 * i),
                (IMU_TOPIC, imu_enc.encode(t_ns, (0.0, 0.0, rng.gauss(9.8, 1.0))), t0 + 7 * i + 2),
                ("/diagnostics", diag_enc.encode(t_ns, diag), t0 + 7 * i + 5)]  # fmt: skip
    return out


@pytest.mark.parametrize(("steps", "chunk_size", "flush_s"),
                         [(2000, 1 << 20, 100.0), (3000, 50_000, 100.0), (3000, 1 << 20, 5e-6),
                          (3, 10, 100.0)])  # fmt: skip
def test_block_writes_give_the_file_mcaps_own_writer_gives(
    tmp_path: Path, steps: int, chunk_size: int, flush_s: float
) -> None:
    # Independent computation: the same messages through mcap's own Writer.add_message (the
    # writer's path when mcap has no chunk builder to append to) give the same bytes, chunk
    # boundaries (size and flush interval: 5e-6 s = every 5000 ns of log time), message
    # indexes, statistics and summary included.
    from ros_nodes.mcap_writer import Ros2McapWriter

    # one set of payloads for both (the templates' CDR padding is rmw's, not always the same)
    sent = _mixed_messages(steps, seed=steps)
    types = {IMU_TOPIC: "sensor_msgs/msg/Imu", CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
             "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    files = []
    for mode in ("blocks", "add_message"):
        (tmp_path / mode).mkdir()
        path = tmp_path / mode / "run.mcap"
        writer = Ros2McapWriter(path, chunk_size=chunk_size, flush_interval_s=flush_s)
        if mode == "add_message":
            writer._blocks = None
        else:
            assert writer._blocks is not None  # mcap 1.x: the block path is the one in use
        channels = {t: writer.add_channel(t, m) for t, m in types.items()}
        for topic, data, log_ns in sent:
            writer.write(channels[topic], data, log_ns)
        writer.close()
        files.append(path.read_bytes())
    assert files[0] == files[1]


def test_recorder_stops_once_the_expected_counts_are_written(tmp_path: Path,
                                                             ros_domain: int) -> None:
    # The launcher's EXPECT line: the recorder stops as soon as it has everything published
    # (here: at once), writes all of it, and says so in its log; a topic it does not record
    # is not waited for.
    pub = _Publisher()
    path = tmp_path / "expect.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ros_nodes.recorder", f"{IMU_TOPIC}:sensor_msgs/msg/Imu",
         f"{CLOCK_TOPIC}:rosgraph_msgs/msg/Clock", "-o", str(path), "--ready", "--stop-on-eof"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.PIPE,
    )  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdin is not None
        assert proc.stdout.readline().strip() == b"READY"
        pub.wait_matched()
        sent = [pub.publish(i) for i in range(500)]
        pub.wait_acked()
        proc.stdin.write(f'EXPECT {{"{IMU_TOPIC}": 500, "{CLOCK_TOPIC}": 500, '
                         f'"/not/recorded": 7}}\n'.encode())  # fmt: skip
        proc.stdin.flush()
        out, err = proc.communicate(timeout=30)
    finally:
        pub.close()
    assert proc.returncode == 0, err.decode()
    assert "every published message is written (1000)" in err.decode()  # of its topics
    assert out.decode().splitlines() == ["CLOSED 1000"]  # what the launcher reports as held
    from ros_nodes.reader import iter_raw

    got = {CLOCK_TOPIC: [], IMU_TOPIC: []}
    for m in iter_raw(path):
        got[m.topic].append(m.data)
    assert got[IMU_TOPIC] == [imu for imu, _ in sent]
    assert got[CLOCK_TOPIC] == [clk for _, clk in sent]
