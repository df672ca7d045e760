"""Recorder node: raw (serialized CDR) subscriptions written to MCAP in the rosbag2 layout.

Topics are given by name (optionally ``name:pkg/msg/Type``), by a regular expression or all at
once; a topic whose type is not given is subscribed as soon as a publisher of it appears in the
graph (checked every ``discovery_period_s``). Log time = receive time (wall clock, integer ns);
publish time = header stamp when the type starts with one. The channel of a topic is
registered at its first message with the QoS and type hash its publishers offer then.

On stop (SIGINT, SIGTERM or ``should_stop()``) the recorder takes every message already
delivered, then writes the summary and closes the file: the MCAP is complete and readable.

A write that fails (full disk) stops the recording: the file keeps its complete chunks
(readable by streaming) and :func:`record` raises RecordingError naming it.

Run as a process: ``python -m ros_nodes.recorder TOPIC[:TYPE]... -o FILE [--regex RE] [--all]
[--ready] [--stop-on-eof] [--bag]``; ``--bag`` writes rosbag2's ``metadata.yaml`` beside it;
``--ready`` prints ``READY`` on stdout once the typed
subscriptions exist and ``CLOSED <messages>`` once the file is closed, ``--stop-on-eof`` also
stops when stdin reaches end of file (the launching process died) or at a line
``EXPECT {json}`` (the published counts, see :meth:`StopFlag.watch_stdin`); a failure is
printed as one ``ERROR <message>`` line on stdout (exit code 2).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ros_nodes.errors import RecordingError, RosGraphError, RosNodesError
from ros_nodes.mcap_writer import ChannelInfo, Ros2McapWriter
from ros_nodes.msgdefs import message_class, normalize_type
from ros_nodes.qos import lossless_qos, qos_to_yaml

logger = logging.getLogger(__name__)

#: Most messages one callback takes from its subscription before returning to the executor.
_BATCH = 256

#: Topics every node may publish that ``--all`` leaves out.
INTERNAL_TOPICS = frozenset({"/rosout", "/parameter_events"})


class TopicRequest(NamedTuple):
    """A topic to record; ``msgtype`` None = learn it from the graph."""

    name: str
    msgtype: str | None = None

    @classmethod
    def parse(cls, text: str) -> TopicRequest:
        """``'/a'`` or ``'/a:sensor_msgs/msg/Imu'``."""
        name, _, msgtype = text.partition(":")
        if not name.startswith("/"):
            raise RosGraphError(f"topic {text!r}: names must be absolute (start with '/')")
        return cls(name, normalize_type(msgtype) if msgtype else None)


@dataclass
class RecordSummary:
    """Messages written per topic."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class Recorder:
    """Subscribes raw and writes every received message to ``writer``.

    Args:
        context: an initialised rclpy context.
        writer: the open MCAP writer (owned by the caller).
        topics: explicit topics.
        regex: also record every topic whose name matches this expression.
        all_topics: also record every topic except :data:`INTERNAL_TOPICS`.
    """

    def __init__(
        self,
        context: Context,
        writer: Ros2McapWriter,
        topics: Sequence[TopicRequest] = (),
        *,
        regex: str | None = None,
        all_topics: bool = False,
        discovery_period_s: float = 0.1,
    ) -> None:
        self.writer = writer
        self.node = Node("cosim_recorder", context=context, enable_rosout=False,
                         start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._wanted = {t.name: t for t in topics}
        self._regex = re.compile(regex) if regex else None
        self._all = all_topics
        self._subscriptions: dict[str, object] = {}
        self.received = 0
        for req in topics:
            if req.msgtype is not None:
                self._subscribe(req.name, req.msgtype, lossless_qos())
        if self._discovering:
            self._discover()
            self.node.create_timer(discovery_period_s, self._discover)

    @property
    def _discovering(self) -> bool:
        return (self._all or self._regex is not None
                or any(t.msgtype is None for t in self._wanted.values()))

    def _wants(self, topic: str) -> bool:
        if topic in self._wanted:
            return True
        if self._regex is not None and self._regex.search(topic):
            return True
        return self._all and topic not in INTERNAL_TOPICS

    def _subscription_qos(self, topic: str) -> QoSProfile:
        """RELIABLE/KEEP_ALL unless a publisher only offers best effort (which would not match)."""
        qos = lossless_qos()
        infos = self.node.get_publishers_info_by_topic(topic)
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if infos and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
        ):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
        return qos

    def _discover(self) -> None:
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions or not self._wants(topic) or not types:
                continue
            if len(types) > 1:
                logger.warning("topic %s has several types %s; recording %s", topic, types,
                               types[0])
            try:
                self._subscribe(topic, types[0], self._subscription_qos(topic))
            except RosGraphError as exc:
                logger.warning("not recording %s: %s", topic, exc)

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        cls = message_class(msgtype)
        self._subscriptions[topic] = self.node.create_subscription(
            cls, topic, self._callback(topic, msgtype, cls), qos, raw=True
        )
        logger.info("recording %s (%s)", topic, msgtype)

    def _callback(self, topic: str, msgtype: str, cls: type) -> Callable[[bytes], None]:
        """The subscription's callback: writes the message the executor took, then takes and
        writes what else is waiting on this subscription (up to ``_BATCH``) without going back
        through the executor, whose per-message wait-set round trip dominated the recorder's
        cost at thousands of messages per second."""
        writer = self.writer
        channel = None

        def on_message(data: bytes) -> None:
            nonlocal channel
            now = time.time_ns()
            if channel is None:
                channel = self._register(topic, msgtype)
            writer.write(channel, data, now)
            n = 1
            handle = self._subscriptions[topic].handle  # type: ignore[attr-defined]
            with handle:
                while n < _BATCH and (taken := handle.take_message(cls, True)) is not None:
                    writer.write(channel, taken[0], time.time_ns())
                    n += 1
            self.received += n

        return on_message

    def _register(self, topic: str, msgtype: str) -> ChannelInfo:
        infos = self.node.get_publishers_info_by_topic(topic)
        hashes = {str(i.topic_type_hash) for i in infos}
        return self.writer.add_channel(
            topic,
            msgtype,
            offered_qos_yaml=qos_to_yaml([i.qos_profile for i in infos]),
            type_hash=hashes.pop() if len(hashes) == 1 else "",
        )

    @property
    def subscribed(self) -> list[str]:
        return sorted(self._subscriptions)

    def spin_until(self, should_stop: Callable[[], bool], *, period_s: float = 0.05) -> None:
        """Process messages until ``should_stop()`` is true."""
        while not should_stop():
            self.executor.spin_once(timeout_sec=period_s)

    def missing(self, expected: Mapping[str, int]) -> int:
        """Messages of ``expected`` (per topic) that this recorder wants and has not written."""
        channels = self.writer.channels
        return sum(max(0, n - (channels[t].count if t in channels else 0))
                   for t, n in expected.items() if self._wants(t))

    def drain(self, *, quiet_s: float = 0.2, max_s: float = 60.0,
              expected: Mapping[str, int] | None = None) -> None:
        """Take what is already delivered (the reader may lag the writer by seconds at high
        rates; acknowledged samples wait in its history): spin until every message of
        ``expected`` (per topic, when known) is written, else until nothing arrives for
        ``quiet_s``; at most ``max_s``."""
        deadline = time.monotonic() + max_s
        last_count, quiet_since = self.received, time.monotonic()
        if expected is not None:
            expected = {t: n for t, n in expected.items() if self._wants(t)}
        while time.monotonic() < deadline:
            if expected is not None and not self.missing(expected):
                logger.info("every published message is written (%d)", sum(expected.values()))
                return
            self.executor.spin_once(timeout_sec=0.02)
            if self.received != last_count:
                last_count, quiet_since = self.received, time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s:
                if expected is not None:  # best-effort streams may lose messages
                    logger.warning("%d published messages never arrived",
                                   self.missing(expected))
                return

    def destroy(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def record(
    path: str | Path,
    topics: Sequence[TopicRequest] = (),
    *,
    regex: str | None = None,
    all_topics: bool = False,
    should_stop: Callable[[], bool],
    on_ready: Callable[[], None] | None = None,
    domain_id: int | None = None,
    bag_metadata: bool = False,
    expected: Callable[[], Mapping[str, int] | None] = lambda: None,
) -> RecordSummary:
    """Record into a new MCAP file until ``should_stop()``; always leaves a closed, complete file.

    ``expected()``, asked once the stop comes: the messages per topic published in all (None:
    unknown); the drain then ends as soon as they are written, not after a quiet period.

    Raises:
        RecordingError: ``path`` exists or cannot be created.
        RosGraphError: nothing to record, or a given type is unknown.
    """
    if not topics and regex is None and not all_topics:
        raise RosGraphError("nothing to record: give topics, a regex or all_topics")
    writer = Ros2McapWriter(path, bag_metadata=bag_metadata)
    try:
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        try:
            recorder = Recorder(context, writer, topics, regex=regex, all_topics=all_topics)
            try:
                if on_ready is not None:
                    on_ready()
                recorder.spin_until(lambda: should_stop() or writer.failed is not None)
                if writer.failed is None:
                    recorder.drain(expected=expected())
            finally:
                recorder.destroy()
        finally:
            context.try_shutdown()
    finally:
        writer.close()
    if writer.failed is not None:
        raise RecordingError(writer.failed)
    return RecordSummary(Path(path), {t: c.count for t, c in writer.channels.items()})


class StopFlag:
    """Set by SIGINT/SIGTERM handlers; callable as a ``should_stop``.

    ``expected``: messages per topic the publisher sent in all (from an ``EXPECT {json}``
    line on stdin, see :meth:`watch_stdin`), or None when unknown.
    """

    def __init__(self) -> None:
        self.stopped = False
        self.expected: dict[str, int] | None = None

    def set(self, *_: object) -> None:
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped

    def install(self) -> None:
        """Route SIGINT and SIGTERM to this flag (main thread only)."""
        signal.signal(signal.SIGINT, self.set)
        signal.signal(signal.SIGTERM, self.set)

    def watch_stdin(self) -> None:
        """Also set the flag when stdin reaches end of file (a thread reads it), or when a
        line ``EXPECT {"topic": count, ...}`` arrives (the launcher's: everything is published
        and acknowledged; :attr:`expected` is set first, so the drain can end at those counts)."""

        def wait_eof() -> None:
            pending = b""
            try:  # raw reads: a buffered reader's lock would block interpreter shutdown
                while chunk := os.read(0, 4096):
                    pending += chunk
                    *lines, pending = pending.split(b"\n")
                    for line in lines:
                        self._command(line)
            except OSError:
                pass
            self.set()

        threading.Thread(target=wait_eof, name="stdin-eof", daemon=True).start()

    def _command(self, line: bytes) -> None:
        if not line.startswith(b"EXPECT "):
            return
        try:
            counts = json.loads(line[7:])
            self.expected = {str(t): int(n) for t, n in counts.items()}
        except (ValueError, AttributeError, TypeError) as exc:
            logger.warning("ignoring a malformed EXPECT line (%s): the drain waits instead", exc)
        self.set()


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m ros_nodes.recorder")
    parser.add_argument("topics", nargs="*", help="TOPIC or TOPIC:pkg/msg/Type")
    parser.add_argument("-o", "--output", required=True, type=Path)
    parser.add_argument("--regex", default=None)
    parser.add_argument("--all", action="store_true", dest="all_topics")
    parser.add_argument("--ready", action="store_true", help="print READY when subscribed")
    parser.add_argument("--bag", action="store_true",
                        help="also write rosbag2's metadata.yaml beside the file")
    parser.add_argument("--stop-on-eof", action="store_true",
                        help="also stop when stdin reaches end of file")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s recorder %(levelname)s %(message)s")
    stop = StopFlag()
    stop.install()
    if args.stop_on_eof:
        stop.watch_stdin()

    def ready() -> None:
        if args.ready:
            sys.stdout.write("READY\n")
            sys.stdout.flush()

    try:
        summary = record(
            args.output,
            [TopicRequest.parse(t) for t in args.topics],
            regex=args.regex,
            all_topics=args.all_topics,
            should_stop=stop,
            on_ready=ready,
            bag_metadata=args.bag,
            expected=lambda: stop.expected,
        )
    except (RosNodesError, OSError) as exc:
        logger.error("%s", exc)
        sys.stdout.write(f"ERROR {exc}\n")
        sys.stdout.flush()
        return 2
    finally:
        # the file is closed: a stop request from now on must not kill the process during
        # interpreter shutdown, which restores the default handlers (but keeps SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    logger.info("%s: %d messages %s", summary.path, summary.total, summary.counts)
    if args.ready:  # the launcher's: what the closed file holds, without reading it again
        sys.stdout.write(f"CLOSED {summary.total}\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
