"""Run a simulation node and the MCAP recorder as separate processes.

:class:`RosLaunch` is what ``cosim run SCENARIO --ros`` uses (with a
:class:`~ros_nodes.feed.FeedSource`: the co-simulation runs in the caller and feeds the node);
:func:`run_with_ros` runs any picklable sample source the same way. Sequence:

1. the domain: the user's (:func:`resolve_domain`) or a free one, with the discovery range
   (:data:`DISCOVERY_RANGES`) in the children's environment only;
2. start the simulation node in a spawned process (``source_factory`` is called there; it must
   be picklable: a module-level function or a functools.partial of one) and
   ``python -m ros_nodes.recorder --regex ... --ready --stop-on-eof``. Both run in their own
   session: a Ctrl-C at the terminal reaches the caller only, which stops them in order. The
   node waits for the recorder's subscriptions, publishes everything and waits for the
   acknowledgements;
3. SIGTERM to the recorder as soon as the node reports; the recorder drains, writes the summary
   and closes the file.

Failures never leave a process behind or a traceback on the terminal: the node reports its
own error in one line (:class:`ChildReport`); SIGINT/SIGTERM to the node stops it after the
acknowledgements of what it published; a recorder that dies leaves an MCAP readable by
streaming (chunks are flushed every second) which :func:`ros_nodes.reader.recording_state`
counts and ``cosim mcap-recover`` closes; the recorder also stops when its stdin reaches EOF,
i.e. when the caller dies, and the node when the caller's feed closes.
"""

from __future__ import annotations

import contextlib
import json
import logging
import multiprocessing
import os
import queue as queue_module
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from ros_nodes.errors import LaunchError, NodeInterrupted, RecordingError
from ros_nodes.node_config import SimulationConfig, SimulationSummary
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


#: Values of ``output.ros.discovery`` and what ROS_AUTOMATIC_DISCOVERY_RANGE they set.
DISCOVERY_RANGES = {"localhost": "LOCALHOST", "subnet": "SUBNET", "off": "OFF",
                    "system-default": "SYSTEM_DEFAULT"}


@dataclass(frozen=True)
class DomainChoice:
    """The ROS domain of a run and where it came from (printed by ``cosim run --ros``)."""

    domain_id: int
    origin: str
    """``"--ros-domain"``, ``"output.ros.domain"``, ``"ROS_DOMAIN_ID"`` or ``"isolated"``."""

    @property
    def isolated(self) -> bool:
        return self.origin == "isolated"


def resolve_domain(
    explicit: int | None = None,
    configured: int | None = None,
    env: Mapping[str, str] | None = None,
) -> DomainChoice:
    """The domain the user gave (``explicit``, then ``configured``, then ROS_DOMAIN_ID), else
    a free one (:func:`free_domain_id`) that no outside node shares.

    Raises:
        LaunchError: ROS_DOMAIN_ID is set but not an integer in [0, 232].
    """
    if explicit is not None:
        return DomainChoice(int(explicit), "--ros-domain")
    if configured is not None:
        return DomainChoice(int(configured), "output.ros.domain")
    text = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    if text:
        if not text.isdigit() or not 0 <= int(text) <= 232:
            raise LaunchError(f"ROS_DOMAIN_ID = {text!r}: must be an integer in [0, 232]")
        return DomainChoice(int(text), "ROS_DOMAIN_ID")
    return DomainChoice(free_domain_id(), "isolated")


def ros_env(
    domain_id: int,
    *,
    discovery: str = "localhost",
    isolated: bool = True,
    base: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """Environment for a child process: ``base`` plus the domain, the discovery range and the
    Fast DDS profile (:func:`with_fastdds_defaults`). An isolated run also drops static peers,
    so that nothing outside this machine's run joins it."""
    if discovery not in DISCOVERY_RANGES:
        raise LaunchError(f"discovery = {discovery!r}, must be one of {sorted(DISCOVERY_RANGES)}")
    env = dict(os.environ if base is None else base)
    with_fastdds_defaults(env)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = DISCOVERY_RANGES[discovery]
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; the range replaces it
    if isolated:
        env.pop("ROS_STATIC_PEERS", None)
    return env


def isolated_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """:func:`ros_env` of an isolated run: localhost-only discovery, no static peers."""
    return ros_env(domain_id, base=base)


class RecorderProcess:
    """``python -m ros_nodes.recorder`` as a child process in its own session.

    Its stdout status lines (``READY``, ``ERROR <message>``) are read by a thread; its stdin is
    a pipe that only this object holds, so the recorder stops (closing its file) when the
    caller dies. :meth:`stop` sends SIGTERM and waits; SIGKILL only after a timeout.
    """

    def __init__(
        self,
        mcap_path: Path,
        *,
        topics: Sequence[str] = (),
        regex: str | None = None,
        env: Mapping[str, str],
        ready_timeout_s: float = 30.0,
        log_path: Path | None = None,
        wait_ready: bool = True,
    ) -> None:
        self.path = mcap_path
        cmd = [sys.executable, "-m", "ros_nodes.recorder", *topics, "-o", str(mcap_path),
               "--ready", "--stop-on-eof", "--bag"]
        if regex:
            cmd += ["--regex", regex]
        self._stop_sent = False
        self._log = open(log_path, "ab") if log_path else subprocess.DEVNULL
        self.ready = threading.Event()
        self.errors: list[str] = []
        self.closed_messages: int | None = None
        """Messages in the file as the recorder closed it (its ``CLOSED n`` line), or None."""
        self.proc = subprocess.Popen(cmd, env=dict(env), stdout=subprocess.PIPE,
                                     stderr=self._log, stdin=subprocess.PIPE,
                                     start_new_session=True)
        self._reader = threading.Thread(target=self._read_status, name="recorder-status",
                                        daemon=True)
        self._reader.start()
        if wait_ready:
            self.wait_ready(ready_timeout_s)

    def _read_status(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            line = raw.decode(errors="replace").strip()
            if line == "READY":
                self.ready.set()
            elif line.startswith("ERROR "):
                self.errors.append(line[6:])
            elif line.startswith("CLOSED ") and line[7:].isdigit():
                self.closed_messages = int(line[7:])

    def wait_ready(self, timeout_s: float) -> None:
        """Block until READY.

        Raises:
            LaunchError: the recorder exited or was not ready in time (it is stopped).
        """
        deadline = time.monotonic() + timeout_s
        while not self.ready.wait(0.1):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                code = self.proc.poll()
                self.stop()
                why = "; ".join(self.errors)
                msg = (f"recorder for {self.path} not ready after {timeout_s} s" if code is None
                       else f"recorder for {self.path} exited with code {code}"
                       + (f": {why}" if why else ""))
                raise LaunchError(msg)

    def finish(self, expected: Mapping[str, int]) -> None:
        """Stop once the messages published per topic (``expected``) are written: a line
        ``EXPECT {json}`` on the recorder's stdin (it stops at once when it has them, instead
        of draining until 0.2 s pass without a message); SIGTERM if the line cannot be sent."""
        line = "EXPECT " + json.dumps({str(t): int(n) for t, n in expected.items()}) + "\n"
        try:
            if self.proc.poll() is None and self.proc.stdin is not None:
                self.proc.stdin.write(line.encode())
                self.proc.stdin.flush()
                return
        except (OSError, ValueError):  # it exited, or its stdin is closed already
            pass
        self.request_stop()

    def request_stop(self) -> None:
        """SIGTERM without waiting (the recorder then drains and closes the file)."""
        if self.proc.poll() is None and not self._stop_sent:
            self.proc.send_signal(signal.SIGTERM)
            self._stop_sent = True

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGTERM, wait for the file to be closed; SIGKILL only after ``timeout_s``."""
        if self.proc.poll() is None:
            self.request_stop()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                logger.error("recorder %d did not stop in %s s, killing it", self.proc.pid,
                             timeout_s)
                self.proc.kill()
                self.proc.wait()
        self._reader.join(2.0)
        if self._log is not subprocess.DEVNULL:
            self._log.close()
            self._log = subprocess.DEVNULL
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                with contextlib.suppress(OSError):
                    pipe.close()
        return int(self.proc.returncode)


@dataclass
class ChildReport:
    """What the simulation node's process reports before it exits.

    ``outcome``: ``"completed"``, ``"interrupted"`` (SIGINT/SIGTERM to it) or ``"failed"``
    (``message`` is the cause in one line, ``Type: text``); ``summary``: what it published.
    """

    outcome: str
    summary: SimulationSummary
    message: str = ""


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _simulation_child(
    source_factory: Callable[[], SampleSource],
    config: SimulationConfig,
    domain_id: int,
    env: Mapping[str, str],
    reports: multiprocessing.Queue,
) -> None:
    with contextlib.suppress(OSError):
        os.setsid()  # a Ctrl-C at the terminal is the caller's to handle
    received: list[int] = []

    def stop(signum: int, _frame: object) -> None:
        received.append(signum)

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    os.environ.clear()
    os.environ.update(env)
    progress = SimulationSummary()
    try:
        from ros_nodes.sim_node import run_simulation  # rclpy: imported by the node's process

        run_simulation(source_factory(), config, domain_id=domain_id,
                       should_stop=lambda: bool(received), progress=progress)
        report = ChildReport("completed", progress)
    except NodeInterrupted:
        report = ChildReport("interrupted", progress, f"stopped by {_signal_name(received[0])}")
    except BaseException as exc:  # reported in one line; the caller decides what to say
        if received:
            report = ChildReport("interrupted", progress,
                                 f"stopped by {_signal_name(received[0])}")
        else:
            report = ChildReport("failed", progress, f"{type(exc).__name__}: {exc}")
    reports.put(report)
    reports.close()
    reports.join_thread()
    if report.outcome != "completed":
        raise SystemExit(1)


class SignalLatch:
    """While active (main thread only), SIGINT/SIGTERM are recorded instead of raising at an
    arbitrary point (a KeyboardInterrupt inside a multiprocessing lock left "release unlocked
    lock" tracebacks). ``armed`` makes the handler raise KeyboardInterrupt at once instead:
    set it while the caller runs code that is safe to interrupt (the co-simulation loop)."""

    def __init__(self) -> None:
        self.received: list[int] = []
        self.armed = False
        self._previous: dict[int, object] = {}

    def _handle(self, signum: int, _frame: object) -> None:
        self.received.append(signum)
        if self.armed:
            self.armed = False
            raise KeyboardInterrupt(_signal_name(signum))

    @property
    def signalled(self) -> str | None:
        """Name of the first signal received, or None."""
        return _signal_name(self.received[0]) if self.received else None

    def __enter__(self) -> SignalLatch:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                current = signal.getsignal(signum)
                # default handlers, or a caller's handler that only turns the signal into an
                # interrupt (marked ``interrupt_only``, as the cosim CLI's SIGTERM handler is)
                if current in (signal.SIG_DFL, signal.default_int_handler) or getattr(
                    current, "interrupt_only", False
                ):
                    self._previous[signum] = current
                    signal.signal(signum, self._handle)
        return self

    def __exit__(self, *_: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]
        self._previous.clear()


@dataclass
class RosRunResult:
    """What a launch produced: the file, the domain, the node's report and the recorder's exit.

    ``problems`` holds one line per failure (empty: everything was published and recorded);
    ``mcap_closed`` says whether the file has its summary (False: recover it by streaming).
    """

    mcap_path: Path
    domain_id: int
    simulation: SimulationSummary
    recorder_exit_code: int
    child: ChildReport | None = None
    problems: list[str] = field(default_factory=list)
    mcap_closed: bool = True
    mcap_messages: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def describe(self) -> str:
        """One line: the problems and what the file holds."""
        from ros_nodes.reader import recover_hint

        held = (f"{self.mcap_path} holds {self.mcap_messages} messages" if self.mcap_closed
                else f"{self.mcap_path} is unfinished (no summary), {self.mcap_messages} "
                     f"messages readable by streaming; {recover_hint(self.mcap_path)}")
        return "; ".join([*self.problems, held])


class RosLaunch:
    """The simulation node's process and the recorder's, started, watched and stopped.

    Args: see :func:`run_with_ros`; ``discovery`` is a key of :data:`DISCOVERY_RANGES` and
    ``isolated`` says the domain is private to this run (static peers are dropped).
    ``topic_types`` (with ``topics`` None): every topic the node will publish and its type,
    known in advance (``cosim run`` knows its points and cars); the recorder then subscribes
    to them as it starts, reliable, instead of waiting until it discovers the node's
    publishers and the node in turn discovers its subscriptions (that second round took up
    to 2.5 s of a run, which waited with a full feed). Only for reliable publishers: a
    reliable subscription does not match a best-effort one.
    """

    def __init__(
        self,
        source_factory: Callable[[], SampleSource],
        mcap_path: str | Path,
        *,
        config: SimulationConfig | None = None,
        topics: Sequence[str] | None = None,
        domain: DomainChoice | None = None,
        discovery: str = "localhost",
        ready_timeout_s: float = 30.0,
        recorder_log: str | Path | None = None,
        topic_types: Mapping[str, str] | None = None,
    ) -> None:
        self.mcap_path = Path(mcap_path)
        if self.mcap_path.exists():
            raise RecordingError(f"{self.mcap_path}: file exists, refusing to overwrite it")
        for topic in topics or ():
            if not re.match(r"^/[A-Za-z0-9_/]+$", topic):
                raise LaunchError(f"topics: {topic!r} is not a valid absolute topic name")
        self.domain = domain or DomainChoice(free_domain_id(), "isolated")
        self.env = ros_env(self.domain.domain_id, discovery=discovery,
                           isolated=self.domain.isolated)
        base = config or SimulationConfig()
        self.config = replace(base, wait_topics=list(topics) if topics is not None else None,
                              wait_subscribers=max(1, base.wait_subscribers))
        self._topics = topics
        self._topic_types = dict(topic_types) if topic_types and topics is None else None
        self._factory = source_factory
        self._ready_timeout_s = ready_timeout_s
        self._recorder_log = Path(recorder_log) if recorder_log else None
        ctx = multiprocessing.get_context("spawn")
        self._reports = ctx.Queue()
        self.child = ctx.Process(
            target=_simulation_child,
            args=(source_factory, self.config, self.domain.domain_id, self.env, self._reports),
            name="cosim-simulation",
        )
        self.recorder: RecorderProcess | None = None
        self.report: ChildReport | None = None
        self._reported = threading.Event()
        self._stopping = threading.Event()
        self._watcher: threading.Thread | None = None

    def start(self, *, wait_ready: bool = True) -> None:
        """Start both processes; ``wait_ready=False`` returns before the recorder is up (the
        node waits for its subscriptions anyway)."""
        logger.info("ROS domain %d (%s), recording to %s", self.domain.domain_id,
                    self.domain.origin, self.mcap_path)
        # SIGINT ignored while the child starts: a Ctrl-C during its imports would print a
        # traceback from a process whose handlers are not installed yet (it inherits SIG_IGN)
        with _sigint_ignored():
            self.child.start()
        try:
            self.recorder = RecorderProcess(
                self.mcap_path,
                topics=self._recorded_topics(),
                regex=None if self._topics is not None or self._topic_types else
                SIMULATION_TOPICS_REGEX,
                env=self.env,
                ready_timeout_s=self._ready_timeout_s,
                log_path=self._recorder_log,
                wait_ready=wait_ready,
            )
        except BaseException:
            self._stop_child(0.0)
            raise
        self._watcher = threading.Thread(target=self._watch, name="node-report", daemon=True)
        self._watcher.start()

    def _recorded_topics(self) -> list[str]:
        if self._topics is not None:
            return list(self._topics)
        if self._topic_types:
            return [f"{topic}:{msgtype}" for topic, msgtype in self._topic_types.items()]
        return []

    def _watch(self) -> None:
        """Thread: take the node's report the moment it is sent and hand the recorder its
        final counts then, so the recorder closes the file while the caller is still busy
        (``cosim run`` makes its report meanwhile) instead of after :meth:`wait`."""
        while not self._stopping.is_set():
            try:
                report = self._reports.get(timeout=0.1)
            except queue_module.Empty:
                continue
            except (EOFError, OSError, ValueError):  # the queue is gone (stop() closed it)
                return
            self.report = report
            if self.recorder is not None:
                # everything is acknowledged: the recorder takes what it still has to and
                # closes while the child tears its node down
                self.recorder.finish(report.summary.published)
            self._reported.set()
            return

    def poll(self, timeout_s: float = 0.2) -> ChildReport | None:
        """The node's report once it has one (None: still running, or it died without one)."""
        if self._watcher is None:
            return None  # not started
        self._reported.wait(timeout_s)
        return self.report if self._reported.is_set() else None

    def wait(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Until the node has reported or exited, or ``should_stop()``."""
        while self.poll() is None and self.child.is_alive() and not should_stop():
            pass

    def _stop_child(self, grace_s: float) -> None:
        if self.child.is_alive():
            self.child.join(grace_s)
        if self.child.is_alive():
            self.child.terminate()  # SIGTERM: the node settles its acknowledgements, exits
            self.child.join(15.0)
        if self.child.is_alive():
            self.child.kill()
            self.child.join()
        if self.report is None:
            self.poll(0.5)
        self._stopping.set()

    def stop(self, grace_s: float = 0.0) -> RosRunResult:
        """Stop the node (after ``grace_s``) and the recorder; say what happened."""
        self._stop_child(grace_s)
        code = self.recorder.stop() if self.recorder is not None else 0
        problems = []
        report = self.report
        if report is None:
            code_c = self.child.exitcode
            how = (f"killed by {_signal_name(-code_c)}" if code_c is not None and code_c < 0
                   else f"exited with code {code_c}")
            problems.append(f"simulation node {how}")
        elif report.outcome != "completed":
            problems.append(f"simulation node {report.outcome}: {report.message}")
        if code != 0 and self.recorder is not None:
            errors = "; ".join(self.recorder.errors)
            how = (f"killed by {_signal_name(-code)}" if code < 0
                   else f"failed: {errors}" if errors else f"exited with code {code}")
            problems.append(f"recorder {how}")
        summary = report.summary if report is not None else SimulationSummary()
        held = self.recorder.closed_messages if self.recorder is not None else None
        if code == 0 and held is not None:  # closed, and the recorder says with how many
            closed, messages = True, held
        else:  # read the file: what a reader would recover
            from ros_nodes.reader import recording_state

            state = recording_state(self.mcap_path)
            closed, messages = state.closed, state.messages
        return RosRunResult(self.mcap_path, self.domain.domain_id, summary, code, report,
                            problems, closed, messages)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_with_ros(
    source_factory: Callable[[], SampleSource],
    mcap_path: str | Path,
    *,
    config: SimulationConfig | None = None,
    topics: Sequence[str] | None = None,
    domain_id: int | None = None,
    discovery: str = "localhost",
    ready_timeout_s: float = 30.0,
    recorder_log: str | Path | None = None,
) -> RosRunResult:
    """Run the simulation node and the recorder as separate processes; write ``mcap_path``.

    Args:
        source_factory: picklable callable returning the SampleSource (called in the child).
        mcap_path: MCAP file to create (must not exist).
        config: simulation node settings (sensors, pacing, QoS); wait_topics is set here.
        topics: topics to record; None = every topic of the simulation node.
        domain_id: ROS domain; None = a free one, isolated (:func:`free_domain_id`).
        discovery: key of :data:`DISCOVERY_RANGES`.
        ready_timeout_s: how long the recorder may take to start.
        recorder_log: file receiving the recorder's log (stderr).

    SIGINT/SIGTERM to the caller (in the main thread, while their handlers are the defaults)
    stop both processes in order and raise LaunchError ``interrupted by SIGINT``.

    Raises:
        RecordingError: ``mcap_path`` exists.
        LaunchError: the recorder did not start, the simulation failed or was interrupted;
            the message says what the MCAP holds.
    """
    domain = None if domain_id is None else DomainChoice(domain_id, "domain_id")
    launch = RosLaunch(source_factory, mcap_path, config=config, topics=topics, domain=domain,
                       discovery=discovery, ready_timeout_s=ready_timeout_s,
                       recorder_log=recorder_log)
    with SignalLatch() as latch:
        launch.start()
        launch.wait(should_stop=lambda: bool(latch.received))
        result = launch.stop()
    if latch.signalled:
        result.problems = [f"interrupted by {latch.signalled}"] + [
            p for p in result.problems if not p.startswith("simulation node interrupted")]
    if not result.ok:
        raise LaunchError(result.describe())
    return result
