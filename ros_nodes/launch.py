"""Run a simulation and the MCAP recorder as separate processes in an isolated ROS domain.

:func:`run_with_ros` is what ``cosim run SCENARIO --ros`` calls. Sequence:

1. pick a free ROS_DOMAIN_ID (:func:`free_domain_id`) and set localhost-only discovery
   (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in the children's environment only;
2. start the simulation node in a spawned process (``source_factory`` is called there; it must
   be picklable: a module-level function or a functools.partial of one) and, meanwhile,
   ``python -m ros_nodes.recorder --regex ... --ready``, waiting for its READY line; the node
   waits for the recorder's subscriptions, publishes everything and waits for the
   acknowledgements;
3. send SIGINT to the recorder as soon as the node reports its summary (while the node
   process shuts down); the recorder drains, writes the summary and closes the file.

If the simulation crashes, or this process gets SIGINT/SIGTERM, step 3 still runs and the
MCAP is complete with everything received; the failure is then raised as LaunchError.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import queue as queue_module
import random
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ros_nodes.errors import LaunchError, RecordingError
from ros_nodes.sim_node import SimulationConfig, SimulationSummary, run_simulation
from ros_nodes.source import SampleSource

logger = logging.getLogger(__name__)

#: Topics of the simulation node, as the recorder's regular expression.
SIMULATION_TOPICS_REGEX = r"^(/clock|/diagnostics|/bridge/[A-Za-z0-9_]+/imu|/train/car\d+/imu)$"

# Fast DDS default port mapping (RTPS spec 9.6.1.1): PB 7400, DG 250, PG 2, d1 10.
_PB, _DG, _PG, _D1 = 7400, 250, 2, 10


def _domain_in_use(domain_id: int, participants: int = 4) -> bool:
    for pid in range(participants):
        port = _PB + _DG * domain_id + _D1 + _PG * pid
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                return True
    return False


def free_domain_id(*, low: int = 10, high: int = 100, rng: random.Random | None = None) -> int:
    """A ROS domain id in [low, high] whose first participants' unicast ports are free.

    Candidates are tried in a random order (from ``rng``, default seeded by pid and time) so
    that concurrent runs on one machine do not pick the same domain.

    Raises:
        LaunchError: every domain in the range looks used.
    """
    rng = rng or random.Random(os.getpid() ^ time.monotonic_ns())
    candidates = list(range(low, high + 1))
    rng.shuffle(candidates)
    for domain_id in candidates:
        if not _domain_in_use(domain_id):
            return domain_id
    raise LaunchError(f"no free ROS domain id in [{low}, {high}]")


#: Fast DDS profile with a 50 ms heartbeat for reliable writers (see the file's comment).
FASTDDS_PROFILES = Path(__file__).with_name("fastdds_profiles.xml")
_FASTDDS_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"


def with_fastdds_defaults(env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Point Fast DDS at :data:`FASTDDS_PROFILES` unless ``env`` names a profile file already.

    With Fast DDS's default 3 s heartbeat, the acknowledgement wait at the end of a run (and
    of a play) took up to 3 s whatever the run's length.
    """
    env.setdefault(_FASTDDS_ENV, str(FASTDDS_PROFILES))
    return env


def isolated_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a child process: ``base`` plus the domain, localhost-only discovery and
    the Fast DDS profile (:func:`with_fastdds_defaults`)."""
    env = dict(os.environ if base is None else base)
    with_fastdds_defaults(env)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


class RecorderProcess:
    """``python -m ros_nodes.recorder`` as a child process; stop() leaves a closed MCAP."""

    def __init__(
        self,
        mcap_path: Path,
        *,
        topics: Sequence[str] = (),
        regex: str | None = None,
        env: Mapping[str, str],
        ready_timeout_s: float = 30.0,
        log_path: Path | None = None,
    ) -> None:
        self.path = mcap_path
        cmd = [sys.executable, "-m", "ros_nodes.recorder", *topics, "-o", str(mcap_path),
               "--ready"]
        if regex:
            cmd += ["--regex", regex]
        self._stop_sent = False
        self._log = open(log_path, "ab") if log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(cmd, env=dict(env), stdout=subprocess.PIPE,
                                     stderr=self._log, stdin=subprocess.DEVNULL)
        self._wait_ready(ready_timeout_s)

    def _wait_ready(self, timeout_s: float) -> None:
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                line = self.proc.stdout.readline()
                if line.strip() == b"READY":
                    return
                if not line:
                    break
            if self.proc.poll() is not None:
                break
        code = self.proc.poll()
        self.stop()
        msg = (f"recorder for {self.path} not ready after {timeout_s} s"
               if code is None else f"recorder for {self.path} exited with code {code}")
        raise LaunchError(msg)

    def request_stop(self) -> None:
        """SIGINT without waiting (the recorder then drains and closes the file)."""
        if self.proc.poll() is None and not self._stop_sent:
            self.proc.send_signal(signal.SIGINT)
            self._stop_sent = True

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGINT, wait for the file to be closed; SIGKILL only after ``timeout_s``."""
        if self.proc.poll() is None:
            self.request_stop()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                logger.error("recorder %d did not stop in %s s, killing it", self.proc.pid,
                             timeout_s)
                self.proc.kill()
                self.proc.wait()
        if self._log is not subprocess.DEVNULL:
            self._log.close()
            self._log = subprocess.DEVNULL
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        return int(self.proc.returncode)


def _simulation_child(
    source_factory: Callable[[], SampleSource],
    config: SimulationConfig,
    domain_id: int,
    queue: multiprocessing.Queue,
) -> None:
    env = isolated_env(domain_id)  # the inherited environment, isolated
    os.environ.clear()
    os.environ.update(env)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    summary = run_simulation(source_factory(), config, domain_id=domain_id)
    queue.put(summary)


def _sigterm_as_interrupt() -> signal.Handlers | None:
    """In the main thread, while SIGTERM has its default action (kill at once, leaving the
    children running and the recorder's file open), make it raise KeyboardInterrupt like
    SIGINT; return the handler to restore, or None when nothing was changed."""
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return None
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    return signal.SIG_DFL


@dataclass
class RosRunResult:
    """What run_with_ros produced."""

    mcap_path: Path
    domain_id: int
    simulation: SimulationSummary
    recorder_exit_code: int


def run_with_ros(
    source_factory: Callable[[], SampleSource],
    mcap_path: str | Path,
    *,
    config: SimulationConfig | None = None,
    topics: Sequence[str] | None = None,
    domain_id: int | None = None,
    ready_timeout_s: float = 30.0,
    recorder_log: str | Path | None = None,
) -> RosRunResult:
    """Run the simulation node and the recorder as separate processes; write ``mcap_path``.

    Args:
        source_factory: picklable callable returning the SampleSource (called in the child).
        mcap_path: MCAP file to create (must not exist).
        config: simulation node settings (sensors, pacing); wait_topics is set here.
        topics: topics to record; None = every topic of the simulation node.
        domain_id: ROS domain; None = :func:`free_domain_id`.
        ready_timeout_s: how long the recorder may take to start.
        recorder_log: file receiving the recorder's log (stderr).

    Raises:
        RecordingError: ``mcap_path`` exists.
        LaunchError: the recorder did not start, or the simulation failed (the MCAP is then
            closed with what was received).
    """
    mcap_path = Path(mcap_path)
    if mcap_path.exists():
        raise RecordingError(f"{mcap_path}: file exists, refusing to overwrite it")
    domain = free_domain_id() if domain_id is None else domain_id
    env = isolated_env(domain)
    base = config or SimulationConfig()
    sim_config = SimulationConfig(
        sensors=base.sensors,
        real_time_factor=base.real_time_factor,
        publish_cars=base.publish_cars,
        publish_diagnostics=base.publish_diagnostics,
        wait_topics=list(topics) if topics is not None else None,
        wait_subscribers=max(1, base.wait_subscribers),
        match_timeout_s=base.match_timeout_s,
        ack_timeout_s=base.ack_timeout_s,
    )
    for topic in topics or ():
        if not re.match(r"^/[A-Za-z0-9_/]+$", topic):
            raise LaunchError(f"topics: {topic!r} is not a valid absolute topic name")
    logger.info("ROS domain %d, recording to %s", domain, mcap_path)
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    child = ctx.Process(target=_simulation_child, args=(source_factory, sim_config, domain, queue),
                        name="cosim-simulation")
    summary: SimulationSummary | None = None
    failure: str | None = None
    recorder: RecorderProcess | None = None
    code = 0
    previous_sigterm = _sigterm_as_interrupt()
    try:
        # the child imports and builds its node while the recorder starts; it publishes
        # nothing before the recorder's subscriptions have matched
        child.start()
        recorder = RecorderProcess(
            mcap_path,
            topics=list(topics) if topics is not None else (),
            regex=None if topics is not None else SIMULATION_TOPICS_REGEX,
            env=env,
            ready_timeout_s=ready_timeout_s,
            log_path=Path(recorder_log) if recorder_log else None,
        )
        while summary is None and child.is_alive():
            try:
                summary = queue.get(timeout=0.2)
            except queue_module.Empty:
                continue
        if summary is not None:
            # everything is acknowledged: the recorder drains and closes while the child
            # tears its node down
            recorder.request_stop()
        child.join()
        if summary is None and not queue.empty():
            summary = queue.get()
        if child.exitcode != 0 or summary is None:
            failure = f"simulation process exited with code {child.exitcode}"
    except KeyboardInterrupt:
        failure = "interrupted (SIGINT/SIGTERM)"
    finally:
        try:
            if child.is_alive():
                child.terminate()  # SIGTERM: the node waits for its acknowledgements, exits
                child.join(15.0)
            if recorder is not None:
                code = recorder.stop()
        finally:
            if previous_sigterm is not None:
                signal.signal(signal.SIGTERM, previous_sigterm)
    if code != 0:
        failure = (failure + "; " if failure else "") + f"recorder exited with code {code}"
    if failure:
        raise LaunchError(f"{failure}; {mcap_path} holds what was received")
    assert summary is not None
    return RosRunResult(mcap_path, domain, summary, code)
