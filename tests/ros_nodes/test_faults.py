"""Fault injection for ``cosim run --ros`` and the MCAP tools: signals to each process, a full
disk for the recorder, truncated and corrupt recordings.

Each case asserts the exit code, one line naming the file, no traceback, and exactly what stays
readable (docs/ros-and-mcap.md, "Failure handling", has the same table). The runs are the quick
scenario paced at real time, so that a signal arrives while messages flow.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import h5py
import pytest

from tests.ros_nodes.conftest import requires_rclpy

pytestmark = requires_rclpy

ROOT = Path(__file__).resolve().parents[2]
END_TIME = 4.0  # s simulated, paced at 1x: the run publishes for about 4 s


_STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_process_left() -> Iterator[None]:
    """A failing case must not leave its run (and the run's children) behind."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)  # its own session: run, node, recorder
            proc.communicate()


def _scenario(tmp_path: Path, end_time: float = END_TIME) -> Path:
    text = (ROOT / "scenarios" / "quick.toml").read_text()
    text = text.replace('end_time = "auto"', f"end_time = {end_time}")
    text = text.replace("exit_length = 80.0", "exit_length = 1000.0")  # on the track to the end
    path = tmp_path / "quick.toml"
    path.write_text(text)
    return path


def _cosim(*args: str, **kwargs: object) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, **kwargs)


def _start_paced_run(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "run"
    proc = _cosim("run", str(_scenario(tmp_path)), "--ros", "--ros-real-time", "1", "--out",
                  str(out), "--quiet", start_new_session=True)
    _STARTED.append(proc)
    mcap = out / "run.mcap"
    deadline = time.monotonic() + 120
    # chunks are written every second of recording: a non-trivial size means messages flow
    while not (mcap.is_file() and mcap.stat().st_size > 4000):
        assert proc.poll() is None, proc.communicate()[1].decode()
        assert time.monotonic() < deadline, "the run did not start publishing"
        time.sleep(0.05)
    return proc, out


def _children(pid: int) -> dict[str, int]:
    """The run's node process and recorder process, by role (the node is the spawned child in
    a session of its own; the report's spawned process stays in the run's)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        _, ppid, _, session = stat.rsplit(")", 1)[1].split()[:4]
        if int(ppid) != pid:
            continue
        if "ros_nodes.recorder" in cmd:
            found["recorder"] = int(entry.name)
        elif "spawn_main" in cmd and int(session) == int(entry.name):
            found["node"] = int(entry.name)
    return found


def _finish(proc: subprocess.Popen, timeout: float = 120) -> tuple[int, list[str]]:
    _, err = proc.communicate(timeout=timeout)
    text = err.decode()
    assert "Traceback" not in text, text
    lines = [ln for ln in text.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, text
    return proc.returncode, lines


def _status(results: Path) -> str:
    with h5py.File(results) as f:
        return str(f.attrs["status"])


def _closed_counts(mcap: Path) -> dict[str, int]:
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, f"{mcap} has no summary"
    return {summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()}


def _stamps_are_the_steps(mcap: Path, dt: float = 1e-3, closed: bool = True) -> int:
    """Every topic holds its first solver steps, in order, without a gap; returns the least
    count. In a closed file the counts differ by at most the step being published when it
    stopped; a streaming prefix ends at a chunk boundary, and the recorder writes each
    subscription's waiting messages together, so there the counts may differ more."""
    from ros_nodes.reader import iter_raw

    per_topic: dict[str, list[int]] = {}
    for m in iter_raw(mcap):
        per_topic.setdefault(m.topic, []).append(m.publish_time_ns)
    ns = set()
    for topic, stamps in per_topic.items():
        n = len(stamps)
        assert stamps == [round((i + 1) * dt * 1e9) for i in range(n)], topic
        ns.add(n)
    if closed:  # the topics of one step are published together
        assert max(ns) - min(ns) <= 1, ns
    return min(ns)


@pytest.mark.parametrize("how", ["group-SIGINT", "SIGTERM"])
def test_signal_to_the_caller_stops_in_one_line_and_keeps_both_files(
    tmp_path: Path, how: str
) -> None:
    proc, out = _start_paced_run(tmp_path)
    if how == "group-SIGINT":  # Ctrl-C at a terminal: the whole foreground process group
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    code, (line,) = _finish(proc)
    name = "SIGINT" if how == "group-SIGINT" else "SIGTERM"
    assert code == (130 if name == "SIGINT" else 143)  # 128 + the signal, as without ROS
    assert line.startswith(f"error: interrupted by {name}: results so far in {out}/results.h5")
    counts = _closed_counts(out / "run.mcap")
    assert f"{out}/run.mcap holds {sum(counts.values())} messages" in line
    n = _stamps_are_the_steps(out / "run.mcap")
    assert 0 < n < END_TIME * 1000
    assert _status(out / "results.h5").startswith("interrupted at step")


def test_sigkill_to_the_recorder_leaves_a_recoverable_file_and_a_complete_run(
    tmp_path: Path,
) -> None:
    proc, out = _start_paced_run(tmp_path)
    os.kill(_children(proc.pid)["recorder"], signal.SIGKILL)
    code, (line,) = _finish(proc)
    mcap = out / "run.mcap"
    from ros_nodes.reader import recording_state

    state = recording_state(mcap)
    assert code == 1
    assert not state.closed and state.messages > 0
    assert (f"recorder killed by SIGKILL; {mcap} is unfinished (no summary), {state.messages} "
            f"messages readable by streaming; 'cosim mcap-recover {mcap}'") in line
    assert _status(out / "results.h5") == "completed"  # the run itself went on
    n = _stamps_are_the_steps(mcap, closed=False)  # streaming: gap-free prefixes

    analyze = _cosim("analyze", str(mcap), "--json")
    stdout, err = analyze.communicate(timeout=120)
    assert analyze.returncode == 0, err.decode()
    assert f"{mcap}: unfinished recording (no summary): reading by streaming" in err.decode()
    import json

    topics = {t["topic"]: t["count"] for t in json.loads(stdout)["topics"]}
    assert min(topics.values()) == n

    recover = _cosim("mcap-recover", str(mcap))
    stdout, err = recover.communicate(timeout=120)
    assert recover.returncode == 0, err.decode()
    fixed = out / "run.recovered.mcap"
    assert f"{fixed}: {state.messages} messages recovered" in stdout.decode()
    assert sum(_closed_counts(fixed).values()) == state.messages
    from rosbags.highlevel import AnyReader

    with AnyReader([fixed]) as reader:  # rosbags needs the summary the recovery wrote
        assert sum(1 for _ in reader.messages()) == state.messages


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL],
                         ids=["SIGTERM", "SIGINT", "SIGKILL"])
def test_signal_to_the_node_keeps_the_run_and_a_closed_mcap(
    tmp_path: Path, signum: signal.Signals
) -> None:
    proc, out = _start_paced_run(tmp_path)
    os.kill(_children(proc.pid)["node"], signum)
    code, (line,) = _finish(proc)
    assert code == 1
    how = ("killed by SIGKILL" if signum == signal.SIGKILL
           else f"interrupted: stopped by {signum.name}")
    assert f"simulation node {how}" in line, line
    assert _status(out / "results.h5") == "completed"
    counts = _closed_counts(out / "run.mcap")  # the recorder was stopped in order
    assert f"{out}/run.mcap holds {sum(counts.values())} messages" in line
    assert 0 < _stamps_are_the_steps(out / "run.mcap") < END_TIME * 1000


def test_sigkill_to_the_caller_leaves_no_process_and_a_closed_mcap(tmp_path: Path) -> None:
    proc, out = _start_paced_run(tmp_path)
    children = _children(proc.pid)
    assert set(children) == {"node", "recorder"}
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 60
    while any(Path(f"/proc/{pid}").exists() and "Z" not in _state(pid)
              for pid in children.values()):
        assert time.monotonic() < deadline, "a child of the killed run is still running"
        time.sleep(0.1)
    # the recorder saw its stdin close and closed the file
    assert sum(_closed_counts(out / "run.mcap").values()) > 0
    _stamps_are_the_steps(out / "run.mcap")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def _recording(tmp_path: Path, n: int = 5000) -> Path:
    """A closed recording of n Imu messages in several chunks (written directly)."""
    from ros_nodes import messages
    from ros_nodes.mcap_writer import Ros2McapWriter

    path = tmp_path / "full.mcap"
    encoder = messages.ImuEncoder("p_imu", 0.0)
    with Ros2McapWriter(path, chunk_size=20_000) as writer:
        channel = writer.add_channel("/bridge/p/imu", "sensor_msgs/msg/Imu")
        for i in range(n):
            writer.write(channel, encoder.encode((i + 1) * 1_000_000, (0.0, 0.0, 9.8)),
                         10**18 + i * 1000)
    return path


def test_truncated_recording_is_read_by_streaming_and_recovered(tmp_path: Path) -> None:
    from ros_nodes.reader import read_imu, recording_state

    full = _recording(tmp_path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    state = recording_state(cut)
    assert not state.closed and 0 < state.messages < 5000
    # what streaming reads is exactly the first messages, stamps 1, 2, ... ms
    stamps = read_imu(cut)["/bridge/p/imu"].stamp_ns
    assert stamps.tolist() == [(i + 1) * 1_000_000 for i in range(state.messages)]

    proc = _cosim("analyze", str(cut))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and "Traceback" not in err.decode()
    assert f"{cut}: unfinished recording (no summary): reading by streaming, " \
           f"{state.messages} messages, stopped at EndOfFile" in err.decode()

    proc = _cosim("mcap-recover", str(cut), "-o", str(tmp_path / "fixed.mcap"))
    stdout, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0
    assert "truncated record" in stdout.decode()
    assert _closed_counts(tmp_path / "fixed.mcap") == {"/bridge/p/imu": state.messages}


def test_corrupt_chunk_is_one_line_exit_2_and_recovery_skips_it(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    full = _recording(tmp_path)
    with full.open("rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 5
    middle = chunks[len(chunks) // 2]
    data = bytearray(full.read_bytes())
    start = middle.chunk_start_offset + middle.chunk_length // 2  # inside its compressed data
    data[start : start + 64] = b"\xff" * 64
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    for command in (["analyze", str(bad)], ["play", str(bad), "--afap"]):
        proc = _cosim(*command)
        _, err = proc.communicate(timeout=120)
        text = err.decode()
        assert proc.returncode == 2, text
        assert "Traceback" not in text
        (line,) = [ln for ln in text.splitlines() if ln.strip()]
        assert re.match(rf"Error: {re.escape(str(bad))}: damaged MCAP file", line), line

    proc = _cosim("mcap-recover", str(bad))
    stdout, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()
    assert "1 damaged chunk(s) skipped" in stdout.decode()
    counts = _closed_counts(tmp_path / "bad.recovered.mcap")
    # one chunk of 20 kB holds ~400 Imu messages; only that one is lost
    assert 4000 < counts["/bridge/p/imu"] < 5000


def test_not_an_mcap_file_is_one_line_exit_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    for command in (["analyze", str(junk)], ["mcap-recover", str(junk)]):
        proc = _cosim(*command)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, err.decode()
        (line,) = err.decode().strip().splitlines()
        assert line.startswith(f"Error: {junk}: not ") and "MCAP" in line, line


def _limit_file_size(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def test_recorder_on_a_full_disk_exits_2_and_keeps_what_it_wrote(
    tmp_path: Path, ros_domain: int
) -> None:
    """The file-size limit (RLIMIT_FSIZE, as a 300 kB disk would) makes a write fail with
    EFBIG, as a full disk gives ENOSPC: the recorder stops, says so and keeps its chunks."""
    from ros_nodes.reader import recording_state
    from ros_nodes.sim_node import SimulationConfig, run_simulation
    from ros_nodes.source import SineSource

    mcap = tmp_path / "full-disk.mcap"
    limit = 300_000
    recorder = subprocess.Popen(
        [sys.executable, "-m", "ros_nodes.recorder", "--regex",
         "^/(clock|diagnostics|bridge/.*)$", "-o", str(mcap), "--ready"],
        cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, preexec_fn=functools.partial(_limit_file_size, limit),
    )
    try:
        assert recorder.stdout is not None
        # Fast DDS may print warnings on stdout first (its shared-memory segments are files)
        while (line := recorder.stdout.readline()) and line.strip() != b"READY":
            pass
        assert line.strip() == b"READY"
        # noisy sensors compress badly: 20 s at 1 kHz of 4 streams is far more than 300 kB
        components = {f"p{k}": [(0.5, 3.0 + k)] for k in range(3)}
        from ros_nodes.sensor import SensorSpec

        sensors = {f"p{k}": SensorSpec(f"p{k}_imu", noise_density_ug=500.0, rate_hz=500.0)
                   for k in range(3)}
        run_simulation(SineSource(components, dt=1e-3, n_steps=20_000),
                       SimulationConfig(sensors=sensors, ack_timeout_s=5.0),
                       domain_id=ros_domain)
        stdout, err = recorder.communicate(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.communicate()
    assert recorder.returncode == 2, err.decode()
    (line,) = [ln for ln in stdout.decode().splitlines() if ln.startswith("ERROR ")]
    assert re.fullmatch(rf"ERROR {re.escape(str(mcap))}: write failed after \d+ messages: "
                        r"File too large", line), line
    assert "Traceback" not in err.decode()
    state = recording_state(mcap)
    assert mcap.stat().st_size <= limit and not state.closed and state.messages > 1000
    _stamps_prefix_per_topic(mcap)


def _stamps_prefix_per_topic(mcap: Path) -> None:
    from ros_nodes.reader import iter_raw

    per_topic: dict[str, list[int]] = {}
    for m in iter_raw(mcap):
        per_topic.setdefault(m.topic, []).append(m.publish_time_ns)
    for topic, stamps in per_topic.items():
        period = 1_000_000 if topic == "/clock" else 2_000_000  # solver step, 500 Hz sensor
        start = stamps[0]
        assert stamps == [start + i * period for i in range(len(stamps))], topic


def test_full_disk_for_the_mcap_during_a_run(tmp_path: Path) -> None:
    """``cosim run --ros`` whose recorder runs out of room while the run goes on: its file-size
    limit is set (RLIMIT_FSIZE via prlimit, writes past it fail with EFBIG as a full disk
    fails with ENOSPC) to 100 kB above what it wrote so far. One line, exit 1; run.mcap keeps
    its complete chunks, readable by streaming; the run and its results complete."""
    proc, out = _start_paced_run(tmp_path)
    mcap = out / "run.mcap"
    recorder = _children(proc.pid)["recorder"]
    limit = mcap.stat().st_size + 100_000
    resource.prlimit(recorder, resource.RLIMIT_FSIZE, (limit, limit))
    code, (line,) = _finish(proc)
    from ros_nodes.reader import recording_state

    state = recording_state(mcap)
    assert code == 1
    assert re.search(rf"recorder failed: {re.escape(str(mcap))}: write failed after \d+ "
                     r"messages: File too large", line), line
    assert (f"{mcap} is unfinished (no summary), {state.messages} messages readable by "
            "streaming") in line
    assert mcap.stat().st_size <= limit and not state.closed and state.messages > 1000
    _stamps_are_the_steps(mcap, closed=False)  # streaming gives gap-free prefixes
    assert _status(out / "results.h5") == "completed"
