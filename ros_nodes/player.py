"""Player: publish a recording again from its raw CDR, with the recorded types and QoS.

Messages are published in log-time order, paced by their log times divided by ``rate``
(``rate=None``: as fast as possible). ``/clock`` is re-published as recorded when the file has
it; otherwise the player publishes a Clock with the recording's log time before each message
(``publish_clock=True``), like ``ros2 bag play --clock``. Publishers are RELIABLE / KEEP_ALL
unless the recording says best effort, and the player can wait for subscribers first.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ros_nodes.errors import RecordingError, RosGraphError
from ros_nodes.messages import clock
from ros_nodes.msgdefs import message_class
from ros_nodes.qos import lossless_qos, qos_from_yaml
from ros_nodes.reader import iter_raw, read_topics

logger = logging.getLogger(__name__)


@dataclass
class PlaySummary:
    """Messages published per topic and loops done."""

    loops: int = 0
    published: dict[str, int] = field(default_factory=dict)


def play(
    path: str | Path,
    *,
    rate: float | None = 1.0,
    loop: bool = False,
    topics: Sequence[str] | None = None,
    publish_clock: bool = True,
    wait_subscribers: int = 0,
    match_timeout_s: float = 30.0,
    should_stop: Callable[[], bool] = lambda: False,
    domain_id: int | None = None,
) -> PlaySummary:
    """Publish the recording at ``path``; return what was published.

    Raises:
        RecordingError: unreadable file or unknown topic.
        RosGraphError: a recorded type has no Python message class here, or subscribers
            did not match in time.
    """
    if rate is not None and not rate > 0.0:
        raise RosGraphError(f"rate = {rate!r}, must be > 0 or None")
    infos = {t.topic: t for t in read_topics(path)}
    chosen = list(infos) if topics is None else list(topics)
    for t in chosen:
        if t not in infos:
            raise RecordingError(f"{path}: topic {t!r} not recorded; has {sorted(infos)}")
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    summary = PlaySummary(published=dict.fromkeys(chosen, 0))
    try:
        node = Node("cosim_player", context=context, enable_rosout=False,
                    start_parameter_services=False)
        pubs = {t: node.create_publisher(message_class(infos[t].msgtype), t,
                                         qos_from_yaml(infos[t].offered_qos_yaml))
                for t in chosen}
        clock_pub = None
        if publish_clock and "/clock" not in infos:
            clock_pub = node.create_publisher(Clock, "/clock", lossless_qos())
        _wait(pubs, wait_subscribers, match_timeout_s)
        while not should_stop():
            wall0 = time.monotonic()
            t0: int | None = None
            for m in iter_raw(path, chosen):
                if should_stop():
                    break
                t0 = m.log_time_ns if t0 is None else t0
                if rate is not None:
                    delay = wall0 + (m.log_time_ns - t0) * 1e-9 / rate - time.monotonic()
                    if delay > 0.0:
                        time.sleep(delay)
                if clock_pub is not None:
                    clock_pub.publish(clock(m.log_time_ns))
                pubs[m.topic].publish(m.data)
                summary.published[m.topic] += 1
            summary.loops += 1
            if not loop:
                break
        for p in pubs.values():
            p.wait_for_all_acked(Duration(seconds=10))
        node.destroy_node()
    finally:
        context.try_shutdown()
    logger.info("played %s: %s", path, summary)
    return summary


def _wait(pubs: dict, need: int, timeout_s: float) -> None:
    if need <= 0:
        return
    deadline = time.monotonic() + timeout_s
    while any(p.get_subscription_count() < need for p in pubs.values()):
        if time.monotonic() > deadline:
            missing = [t for t, p in pubs.items() if p.get_subscription_count() < need]
            raise RosGraphError(f"no {need} subscriber(s) after {timeout_s} s on {missing}")
        time.sleep(0.01)
