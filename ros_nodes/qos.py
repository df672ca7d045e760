"""QoS used by the simulation node and the recorder, and its rosbag2 YAML form.

Nothing may be lost between the simulation and the recorder, so both sides use RELIABLE,
KEEP_ALL, VOLATILE: a reliable writer keeps every sample until the matched reader has
acknowledged it, and the simulation waits for those acknowledgements before it stops.
"""

from __future__ import annotations

from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from ros_nodes.node_config import QOS_CHOICES as _QOS_CHOICES

#: Infinite duration as rmw spells it (RMW_DURATION_INFINITE).
_INFINITE_SEC = 9223372036
_INFINITE_NSEC = 854775807
_INFINITE_NS = 2**63 - 1


def lossless_qos() -> QoSProfile:
    """RELIABLE, KEEP_ALL, VOLATILE: the profile of every stream of the simulation node."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


#: Names of the sensor-stream QoS choices (scenario ``output.ros.qos``, ``--ros-qos``).
QOS_CHOICES = _QOS_CHOICES


def sensor_qos(choice: str = "reliable") -> QoSProfile:
    """QoS of the sensor streams: :func:`lossless_qos` or rclpy's sensor-data profile
    (BEST_EFFORT, KEEP_LAST 5, VOLATILE), for live consumers that prefer fresh data to
    complete data."""
    if choice == "reliable":
        return lossless_qos()
    if choice == "sensor-data":
        from rclpy.qos import qos_profile_sensor_data

        return QoSProfile(
            history=qos_profile_sensor_data.history,
            depth=qos_profile_sensor_data.depth,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
    raise ValueError(f"qos = {choice!r}, must be one of {QOS_CHOICES}")


def _duration(d: Duration) -> dict[str, int]:
    ns = d.nanoseconds
    if ns in (0, _INFINITE_NS):
        return {"sec": _INFINITE_SEC, "nsec": _INFINITE_NSEC}
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _qos_dict(qos: QoSProfile) -> dict[str, Any]:
    return {
        "history": HistoryPolicy(qos.history).name.lower(),
        "depth": int(qos.depth),
        "reliability": ReliabilityPolicy(qos.reliability).name.lower(),
        "durability": DurabilityPolicy(qos.durability).name.lower(),
        "deadline": _duration(qos.deadline),
        "lifespan": _duration(qos.lifespan),
        "liveliness": LivelinessPolicy(qos.liveliness).name.lower(),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_to_yaml(profiles: list[QoSProfile]) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML (a list, one entry per publisher)."""
    return yaml.safe_dump([_qos_dict(q) for q in profiles], sort_keys=False)


def _policy(enum: Any, value: Any, default: Any) -> Any:
    if isinstance(value, int):
        return enum(value)
    name = str(value).upper()
    return enum[name] if name in enum.__members__ else default


def qos_from_yaml(text: str) -> QoSProfile:
    """Profile to re-publish a recorded topic: reliability and durability of the first offer.

    History is always KEEP_ALL (the player must not drop what it replays); an empty or
    unreadable text gives :func:`lossless_qos`.
    """
    try:
        items = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        items = None
    qos = lossless_qos()
    if isinstance(items, list) and items and isinstance(items[0], dict):
        first = items[0]
        rel = _policy(ReliabilityPolicy, first.get("reliability"), ReliabilityPolicy.RELIABLE)
        dur = _policy(DurabilityPolicy, first.get("durability"), DurabilityPolicy.VOLATILE)
        if rel in (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT):
            qos.reliability = rel
        if dur in (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL):
            qos.durability = dur
    return qos
