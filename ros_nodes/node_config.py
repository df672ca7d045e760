"""What the simulation node is asked to do and what it reports, without importing rclpy.

:class:`SimulationConfig` and :class:`SimulationSummary` travel between processes (the launcher
pickles the config to the node's process, the node sends its summary back); the launcher and
``cosim run --ros`` use them without a ROS node of their own, so they live here, apart from
:mod:`ros_nodes.sim_node` and its rclpy import (about 50-90 ms of the run's start-up).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from ros_nodes.errors import RosGraphError
from ros_nodes.sensor import SensorSpec

#: Values of ``SimulationConfig.qos`` (``ros_nodes.qos.sensor_qos`` turns them into profiles).
QOS_CHOICES = ("reliable", "sensor-data")

DIAGNOSTICS_TOPIC = "/diagnostics"
CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class SimulationConfig:
    """How the simulation node publishes.

    Attributes:
        sensors: point name (or ``car<k>``) -> sensor spec; unlisted ones are ideal sensors
            (every solver sample, gravity included, no noise).
        real_time_factor: None = as fast as possible; r > 0 paces simulated time at r x wall.
        publish_cars: publish /train/car<k>/imu when the source reports car bodies.
        publish_diagnostics: publish /diagnostics when the source reports diagnostics.
        wait_topics: topics that must be matched before the first message; None = all topics.
        wait_subscribers: subscriptions each awaited topic needs (0 = do not wait).
        match_timeout_s: how long to wait for the subscriptions.
        ack_timeout_s: how long to wait at the end for all acknowledgements.
        qos: QoS of the sensor streams: ``"reliable"`` (RELIABLE, KEEP_ALL: nothing is lost,
            the node waits for acknowledgements) or ``"sensor-data"`` (rclpy's sensor-data
            profile: BEST_EFFORT, KEEP_LAST 5; a slow subscriber loses messages instead of
            slowing the run). /clock and /diagnostics stay reliable.
        sensor_subscribers: subscriptions each sensor stream waits for besides
            ``wait_subscribers`` (outside consumers that must see every message).
    """

    sensors: Mapping[str, SensorSpec] = field(default_factory=dict)
    real_time_factor: float | None = None
    publish_cars: bool = True
    publish_diagnostics: bool = True
    wait_topics: Sequence[str] | None = None
    wait_subscribers: int = 1
    match_timeout_s: float = 30.0
    ack_timeout_s: float = 30.0
    qos: str = "reliable"
    sensor_subscribers: int = 0

    def __post_init__(self) -> None:
        if self.qos not in QOS_CHOICES:
            raise RosGraphError(f"qos = {self.qos!r}, must be one of {QOS_CHOICES}")
        if self.real_time_factor is not None and not self.real_time_factor > 0.0:
            msg = f"real_time_factor = {self.real_time_factor!r}, must be > 0 or None"
            raise RosGraphError(msg)
        if self.wait_subscribers < 0:
            raise RosGraphError(f"wait_subscribers = {self.wait_subscribers!r}, must be >= 0")


@dataclass
class SimulationSummary:
    """What a run published: steps, last simulated time, messages per topic.

    ``max_lag_s`` (paced runs only): the largest delay of a step's last message behind its
    schedule ``wall0 + t / real_time_factor``; a bounded lag means the factor was held.
    """

    steps: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    published: dict[str, int] = field(default_factory=dict)
    max_lag_s: float = 0.0

    @property
    def total_messages(self) -> int:
        return sum(self.published.values())
