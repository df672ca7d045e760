"""One reader facade for MCAP recordings (ours or other tools'), on the mcap library.

Raw access (:func:`iter_raw`, for the player) and decoded sensor_msgs/Imu series
(:func:`read_imu`, for the analysis, decoded by mcap-ros2-support from the embedded schemas).
Low-level errors are translated into RecordingError naming the file.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import BinaryIO, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from numpy.typing import NDArray

from ros_nodes.errors import RecordingError

IMU_TYPES = frozenset({"sensor_msgs/msg/Imu", "sensor_msgs/Imu"})


class TopicInfo(NamedTuple):
    """A recorded topic as the summary describes it."""

    topic: str
    msgtype: str
    message_count: int
    offered_qos_yaml: str
    type_hash: str


class RawMessage(NamedTuple):
    """One serialized message with its times (integer ns)."""

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


class ImuSeries(NamedTuple):
    """Decoded linear accelerations of one Imu topic, in file order.

    Attributes:
        topic, frame_id: names.
        stamp_ns: header stamps (int64, ns).
        log_time_ns: receive/log times (int64, ns).
        acc: (n, 3) linear acceleration in m/s^2 as recorded (gravity included if it was).
        variance: (n, 3) diagonal of linear_acceleration_covariance.
    """

    topic: str
    frame_id: str
    stamp_ns: NDArray[np.int64]
    log_time_ns: NDArray[np.int64]
    acc: NDArray[np.float64]
    variance: NDArray[np.float64]


def _open(path: Path) -> BinaryIO:
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    return path.open("rb")


def read_topics(path: str | Path) -> list[TopicInfo]:
    """Topics of a recording with their counts (from the summary, else by scanning)."""
    path = Path(path)
    with _open(path) as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                counts: dict[int, int] = {}
                channels, schemas = {}, {}
                for schema, channel, _ in reader.iter_messages():
                    counts[channel.id] = counts.get(channel.id, 0) + 1
                    channels[channel.id] = channel
                    schemas[channel.id] = schema
            else:
                channels = summary.channels
                schemas = {cid: summary.schemas.get(c.schema_id) for cid, c in channels.items()}
                stats = summary.statistics
                counts = dict(stats.channel_message_counts) if stats else {}
        except (McapError, EOFError, ValueError, KeyError) as exc:
            raise RecordingError(f"{path}: not a readable MCAP file ({exc})") from None
    out = []
    for cid, ch in sorted(channels.items()):
        schema = schemas.get(cid)
        out.append(TopicInfo(
            ch.topic, schema.name if schema else "", counts.get(cid, 0),
            ch.metadata.get("offered_qos_profiles", ""), ch.metadata.get("topic_type_hash", ""),
        ))
    return out


def iter_raw(path: str | Path, topics: Sequence[str] | None = None) -> Iterator[RawMessage]:
    """Every message in log-time order, optionally only ``topics``."""
    path = Path(path)
    with _open(path) as f:
        try:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics is not None else None, log_time_order=True
            ):
                yield RawMessage(channel.topic, schema.name if schema else "",
                                 message.log_time, message.publish_time, message.data)
        except (McapError, EOFError, ValueError) as exc:
            raise RecordingError(f"{path}: not a readable MCAP file ({exc})") from None


def read_imu(path: str | Path, topics: Sequence[str] | None = None) -> dict[str, ImuSeries]:
    """Decode every sensor_msgs/Imu topic (or the given ones) of a recording.

    Raises:
        RecordingError: unreadable file, or a requested topic is absent or not an Imu.
    """
    path = Path(path)
    infos = {t.topic: t for t in read_topics(path)}
    imu_topics = [t for t, i in infos.items() if i.msgtype in IMU_TYPES]
    if topics is not None:
        for t in topics:
            if t not in infos:
                raise RecordingError(f"{path}: topic {t!r} not recorded; has {sorted(infos)}")
            if t not in imu_topics:
                raise RecordingError(f"{path}: topic {t!r} is {infos[t].msgtype}, not an Imu")
        imu_topics = list(topics)
    rows: dict[str, list[tuple[int, int, float, float, float, float, float, float]]] = {
        t: [] for t in imu_topics
    }
    frames: dict[str, str] = {}
    if imu_topics:
        with _open(path) as f:
            try:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                for _, channel, message, msg in reader.iter_decoded_messages(
                    topics=imu_topics, log_time_order=True
                ):
                    a, c, st = msg.linear_acceleration, msg.linear_acceleration_covariance, \
                        msg.header.stamp
                    frames.setdefault(channel.topic, msg.header.frame_id)
                    rows[channel.topic].append((
                        st.sec * 1_000_000_000 + st.nanosec, message.log_time,
                        a.x, a.y, a.z, c[0], c[4], c[8],
                    ))
            except (McapError, EOFError, ValueError) as exc:
                raise RecordingError(f"{path}: cannot decode Imu messages ({exc})") from None
    out = {}
    for topic, r in rows.items():
        arr = np.array(r, dtype=float).reshape(-1, 8)
        ints = np.array([(x[0], x[1]) for x in r], dtype=np.int64).reshape(-1, 2)
        out[topic] = ImuSeries(topic, frames.get(topic, ""), ints[:, 0], ints[:, 1],
                               arr[:, 2:5], arr[:, 5:8])
    return out
