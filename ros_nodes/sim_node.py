"""Simulation node: advances a :class:`~ros_nodes.source.SampleSource` and publishes its streams.

Per solver step, in simulated time: ``/clock`` (rosgraph_msgs/Clock), one sensor_msgs/Imu per
observation point on ``/bridge/<point>/imu`` (after that point's sensor model), optional car-body
IMUs on ``/train/car<k>/imu`` and a diagnostic_msgs/DiagnosticArray on ``/diagnostics``. Every
publisher is RELIABLE / KEEP_ALL (:func:`ros_nodes.qos.lossless_qos`). Before the first message
the node waits until each awaited topic has ``wait_subscribers`` matched subscriptions, and
after the last one until every subscriber has acknowledged every message, so a recorder that
was matched at the start receives everything.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from ros_nodes import messages
from ros_nodes.errors import NodeInterrupted, RosGraphError
from ros_nodes.node_config import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    SimulationConfig,
    SimulationSummary,
)
from ros_nodes.qos import lossless_qos, sensor_qos
from ros_nodes.sensor import SensorModel, ideal
from ros_nodes.source import SampleSource

logger = logging.getLogger(__name__)

class _Stream:
    """One IMU stream: publisher, sensor model, frame."""

    __slots__ = ("encoder", "model", "passthrough", "publish", "publisher", "topic")

    def __init__(self, topic: str, publisher: Publisher, model: SensorModel) -> None:
        self.topic = topic
        self.publisher = publisher
        # serialized bytes straight to rcl: Publisher.publish only adds a type check and a
        # context manager around this call (the node is single-threaded, and destroyed last)
        self.publish = publisher.handle.publish_raw
        self.model = model
        self.passthrough = model.passthrough
        self.encoder = messages.ImuEncoder(model.spec.frame_id, model.spec.variance_m2_s4)


class SimulationNode:
    """rclpy node publishing a sample source; create inside an initialised context."""

    def __init__(
        self, context: Context, source: SampleSource, config: SimulationConfig | None = None
    ) -> None:
        self.config = config or SimulationConfig()
        self.source = source
        self.node = Node(
            "cosim_simulation",
            context=context,
            enable_rosout=False,
            start_parameter_services=False,
        )
        qos: QoSProfile = sensor_qos(self.config.qos)
        self._clock = self.node.create_publisher(Clock, CLOCK_TOPIC, lossless_qos())
        self._points: dict[str, _Stream] = {}
        for name in source.point_names:
            spec = self.config.sensors.get(name) or ideal(messages.point_frame(name))
            topic = messages.point_topic(name)
            self._points[name] = _Stream(
                topic, self.node.create_publisher(Imu, topic, qos), SensorModel(spec, source.dt)
            )
        self._cars: dict[int, _Stream] = {}
        if self.config.publish_cars:
            for k in source.car_indices:
                spec = self.config.sensors.get(f"car{k}") or ideal(messages.car_frame(k))
                topic = messages.car_topic(k)
                self._cars[k] = _Stream(
                    topic, self.node.create_publisher(Imu, topic, qos), SensorModel(spec, source.dt)
                )
        self._diag = None
        if self.config.publish_diagnostics:
            self._diag = self.node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                    lossless_qos())
        self.summary = SimulationSummary(published=dict.fromkeys(self.publishers, 0))

    @property
    def publishers(self) -> dict[str, Publisher]:
        """Every publisher by topic."""
        pubs = {CLOCK_TOPIC: self._clock}
        pubs.update({s.topic: s.publisher for s in self._points.values()})
        pubs.update({s.topic: s.publisher for s in self._cars.values()})
        if self._diag is not None:
            pubs[DIAGNOSTICS_TOPIC] = self._diag
        return pubs

    def wait_for_subscribers(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Block until every awaited topic has the configured number of matched subscriptions.

        Raises:
            RosGraphError: timeout, naming the topics still unmatched.
            NodeInterrupted: ``should_stop()`` turned true meanwhile.
        """
        base = self.config.wait_subscribers
        if base == 0 and self.config.sensor_subscribers == 0:
            return
        pubs = self.publishers
        wanted = list(pubs) if self.config.wait_topics is None else list(self.config.wait_topics)
        unknown = [t for t in wanted if t not in pubs]
        if unknown:
            raise RosGraphError(f"wait_topics {unknown} are not published by this run")
        sensors = {s.topic for s in (*self._points.values(), *self._cars.values())}
        need = dict.fromkeys(wanted, base)
        if self.config.sensor_subscribers:
            for t in sensors:
                need[t] = need.get(t, 0) + self.config.sensor_subscribers
        deadline = time.monotonic() + self.config.match_timeout_s
        while True:
            missing = [t for t, n in need.items() if n and pubs[t].get_subscription_count() < n]
            if not missing:
                logger.info("all %d topics matched", len(need))
                return
            if should_stop():
                raise NodeInterrupted("stopped while waiting for subscribers")
            if time.monotonic() > deadline:
                counts = {t: need[t] for t in sorted(missing)}
                msg = (f"matched subscriptions missing after {self.config.match_timeout_s} s "
                       f"(needed per topic: {counts})")
                raise RosGraphError(msg)
            time.sleep(0.01)

    def _publish_imu(self, stream: _Stream, t: float, acc: tuple[float, float, float],
                     counts: dict[str, int]) -> None:
        encode, publish = stream.encoder.encode, stream.publish
        if stream.passthrough:
            publish(encode(messages.to_ns(t), stream.model.ideal(acc)))
            counts[stream.topic] += 1
            return
        outputs = stream.model.push(t, acc)
        for tk, measured in outputs:
            publish(encode(messages.to_ns(tk), measured))
        counts[stream.topic] += len(outputs)

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> SimulationSummary:
        """Wait for subscribers, publish every sample of the source, wait for acknowledgements.

        :attr:`summary` holds what was published so far, also after a failure.

        Raises:
            NodeInterrupted: ``should_stop()`` turned true (checked before every sample); what
                was published before is acknowledged first.
        """
        self.wait_for_subscribers(should_stop)
        summary = self.summary
        counts = summary.published
        rtf = self.config.real_time_factor
        wall0 = time.monotonic()
        last_t = None
        clock_encoder = messages.ClockEncoder()
        diag_encoder = messages.DiagnosticsEncoder()
        monotonic = time.monotonic
        publish_clock = self._clock.handle.publish_raw
        publish_diag = self._diag.handle.publish_raw if self._diag is not None else None
        try:
            for sample in self.source:
                if should_stop():
                    raise NodeInterrupted(f"stopped at t = {summary.sim_time_s:.6g} s")
                if last_t is not None and not sample.t > last_t:
                    msg = f"source time went from {last_t!r} to {sample.t!r} s: must increase"
                    raise RosGraphError(msg)
                last_t = sample.t
                if rtf is not None:
                    due = wall0 + sample.t / rtf
                    delay = due - monotonic()
                    if delay > 0.0:
                        time.sleep(delay)
                t_ns = messages.to_ns(sample.t)
                publish_clock(clock_encoder.encode(t_ns))
                counts[CLOCK_TOPIC] += 1
                for name, stream in self._points.items():
                    try:
                        acc = sample.points[name]
                    except KeyError:
                        msg = f"sample at t = {sample.t} s lacks observation point {name!r}"
                        raise RosGraphError(msg) from None
                    self._publish_imu(stream, sample.t, acc, counts)
                if sample.car_bodies is not None:
                    for k, stream in self._cars.items():
                        self._publish_imu(stream, sample.t, sample.car_bodies[k], counts)
                if self._diag is not None and sample.diagnostics is not None:
                    publish_diag(diag_encoder.encode(t_ns, sample.diagnostics))
                    counts[DIAGNOSTICS_TOPIC] += 1
                summary.steps += 1
                summary.sim_time_s = sample.t
                if rtf is not None:
                    summary.max_lag_s = max(summary.max_lag_s, monotonic() - due)
        except BaseException:
            # a crash or SIGINT/SIGTERM of the run: hand over what was published so far, so the
            # recording holds it, then fail
            self._settle_after_failure()
            raise
        self.wait_for_acknowledgements()
        summary.wall_time_s = time.monotonic() - wall0
        logger.info("published %d messages in %d steps (%.2f s wall)",
                    summary.total_messages, summary.steps, summary.wall_time_s)
        return summary

    def _settle_after_failure(self) -> None:
        timeout = Duration(nanoseconds=int(min(self.config.ack_timeout_s, 10.0) * 1e9))
        try:
            for topic, pub in self.publishers.items():
                if not pub.wait_for_all_acked(timeout):
                    logger.warning("%s: messages not acknowledged after the failure", topic)
        except BaseException as exc:  # a second signal: give up waiting, keep the first error
            logger.warning("stopped waiting for acknowledgements: %r", exc)

    def wait_for_acknowledgements(self) -> None:
        """Block until every subscriber acknowledged every message (RELIABLE delivery).

        Raises:
            RosGraphError: naming the topics not acknowledged within ack_timeout_s.
        """
        timeout = Duration(nanoseconds=int(self.config.ack_timeout_s * 1e9))
        late = [t for t, p in self.publishers.items() if not p.wait_for_all_acked(timeout)]
        if late:
            raise RosGraphError(f"messages not acknowledged within "
                                f"{self.config.ack_timeout_s} s on {late}")

    def destroy(self) -> None:
        self.node.destroy_node()


def run_simulation(
    source: SampleSource,
    config: SimulationConfig | None = None,
    *,
    domain_id: int | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    progress: SimulationSummary | None = None,
) -> SimulationSummary:
    """Run ``source`` through a :class:`SimulationNode` in a private rclpy context.

    The context is created and shut down here (no global rclpy state is touched); the
    discovery range comes from the environment (ROS_AUTOMATIC_DISCOVERY_RANGE). ``progress``,
    when given, is updated with what was published (so a caller sees it after a failure).
    """
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = SimulationNode(context, source, config)
        if progress is not None:
            node.summary = progress
            progress.published.update(dict.fromkeys(node.publishers, 0))
        try:
            return node.run(should_stop)
        finally:
            node.destroy()
    finally:
        context.try_shutdown()
