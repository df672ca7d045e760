"""MCAP writer in the rosbag2 layout (profile ``ros2``), on top of the ``mcap`` library.

Layout, as rosbag2's MCAP storage plugin writes it: header profile ``ros2``; one schema per
message type (name ``pkg/msg/Type``, encoding ``ros2msg``, data = definition with dependencies);
one channel per topic (message encoding ``cdr``, metadata ``offered_qos_profiles`` = YAML list
and ``topic_type_hash`` = ``RIHS01_...``); zstd-compressed chunks; summary with statistics,
chunk and message indexes. Times are integer ns. An existing file is never overwritten.

rosbag2 metadata: at close the writer adds the metadata record ``rosbag2`` with key
``serialized_metadata`` (the bag information as YAML, version 9, as rosbag2's MCAP plugin does)
and, with ``bag_metadata=True``, writes ``metadata.yaml`` beside the file, so that the folder
is a rosbag2 bag (``ros2 bag info DIR``, ``rosbags.rosbag2.Reader(DIR)``).

Write path: :meth:`Ros2McapWriter.write` only appends the message to lists; the messages go
into the chunk in blocks (when a chunk's worth is waiting, at every flush and at close): their
Message record heads built in one numpy array, joined with the payloads in arrival order, and
the chunk's message index kept as arrays (``ros_nodes.mcap_records``, shared with
``cosim.shm.mcap_bulk`` for same-layout blocks). mcap's per-message ``add_message`` (about
40-50 us a message in Python: a record object, eight ``struct.pack`` calls, an index tuple,
and two more packs per index entry at the chunk's end) was the recorder's largest cost. The
file is byte-for-byte what mcap's writer writes for the same messages in the same order
(``tests/ros_nodes/test_recorder.py``); chunk compression, chunk indexes, statistics and the
summary stay mcap's own.

Fault tolerance: the chunk in progress is written out at least every ``flush_interval_s`` of
log time, so a recorder that is killed loses at most that much and leaves a file whose complete
chunks a streaming reader recovers (``ros_nodes.reader``, ``cosim mcap-recover``). A write that
fails (full disk, file size limit) is reported once in :attr:`Ros2McapWriter.failed`; later
messages are dropped and :meth:`close` does not raise, so the process can still say what
happened.
"""

from __future__ import annotations

import logging
import struct
from importlib.metadata import version
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
import yaml
from mcap.writer import CompressionType, Writer

from ros_nodes.errors import RecordingError
from ros_nodes.mcap_records import MESSAGE_HEAD, MESSAGE_OPCODE, ArrayIndex
from ros_nodes.msgdefs import leading_stamp, normalize_type, schema_text

logger = logging.getLogger(__name__)


_LE_STAMP = struct.Struct("<iI")
_BE_STAMP = struct.Struct(">iI")

class _BlockAppender:
    """Appends blocks of messages to an mcap ``Writer``'s chunk in progress.

    Uses the Writer's chunk builder, statistics and chunk-size check, name-mangled private
    members of mcap 1.x (``_Writer__chunk_builder``, ``_Writer__statistics``,
    ``_Writer__maybe_finalize_chunk``); :meth:`attach` returns None when one is missing, and the
    writer then goes message by message through ``add_message``.
    """

    def __init__(self, chunk: Any, stats: Any, finalize: Any) -> None:
        self.chunk = chunk
        self.stats = stats
        self.finalize_if_full = finalize
        """Write the chunk out once it holds more than the chunk size (mcap's own rule)."""

    @classmethod
    def attach(cls, writer: Writer) -> _BlockAppender | None:
        chunk = getattr(writer, "_Writer__chunk_builder", None)
        stats = getattr(writer, "_Writer__statistics", None)
        finalize = getattr(writer, "_Writer__maybe_finalize_chunk", None)
        if chunk is None or stats is None or finalize is None or not all(
            hasattr(chunk, a) for a in ("record_writer", "message_indices", "num_messages")
        ):
            return None
        return cls(chunk, stats, finalize)

    @property
    def chunk_bytes(self) -> int:
        return int(self.chunk.count)

    def append(self, channels: list[int], sequences: list[int], log_times: list[int],
               publish_times: list[int], payloads: list[bytes]) -> None:
        """Message records for these messages (in this order) into the chunk."""
        n = len(payloads)
        if n == 0:
            return
        sizes = np.fromiter(map(len, payloads), dtype=np.uint64, count=n)
        head = np.empty(n, MESSAGE_HEAD)
        head["op"] = MESSAGE_OPCODE
        head["length"] = sizes + np.uint64(MESSAGE_HEAD.itemsize - 9)
        cids = np.array(channels, dtype=np.uint16)
        head["channel"] = cids
        head["sequence"] = sequences
        logs = np.array(log_times, dtype=np.uint64)
        head["log_time"] = logs
        head["publish_time"] = publish_times
        heads = head.tobytes()
        w = MESSAGE_HEAD.itemsize
        parts: list[bytes] = [b""] * (2 * n)
        parts[0::2] = [heads[i : i + w] for i in range(0, n * w, w)]
        parts[1::2] = payloads
        chunk, stats = self.chunk, self.stats
        record_sizes = sizes + np.uint64(w)
        offsets = np.uint64(chunk.count) + np.cumsum(record_sizes) - record_sizes
        for cid in dict.fromkeys(channels):  # first-seen order, as mcap's own index dict
            sel = cids == cid
            index = chunk.message_indices.get(cid)
            if not isinstance(index, ArrayIndex):
                index = chunk.message_indices[cid] = ArrayIndex(cid)
            index.parts.append(np.stack([logs[sel], offsets[sel]], axis=1))
            stats.channel_message_counts[cid] += int(np.count_nonzero(sel))
        first, last = int(logs.min()), int(logs.max())
        if chunk.num_messages == 0:
            chunk.message_start_time, chunk.message_end_time = first, last
        else:
            chunk.message_start_time = min(chunk.message_start_time, first)
            chunk.message_end_time = max(chunk.message_end_time, last)
        chunk.num_messages += n
        chunk.record_writer.write(b"".join(parts))
        if stats.message_count == 0:
            stats.message_start_time = first
        else:
            stats.message_start_time = min(stats.message_start_time, first)
        stats.message_end_time = max(stats.message_end_time, last)
        stats.message_count += n


def header_stamp_ns(data: bytes) -> int | None:
    """Stamp (ns) at the start of a CDR payload whose first field is a Time, else None."""
    if len(data) < 12:
        return None
    fmt = "<iI" if data[1] & 1 else ">iI"  # encapsulation id 0x0001 = CDR little endian
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nsec


class ChannelInfo:
    """One registered topic: its id, type, whether it carries a leading stamp, and a counter."""

    __slots__ = ("channel_id", "count", "msgtype", "offered_qos_yaml", "stamped", "topic",
                 "type_hash")

    def __init__(self, channel_id: int, topic: str, msgtype: str, stamped: bool,
                 offered_qos_yaml: str = "", type_hash: str = "") -> None:
        self.channel_id = channel_id
        self.topic = topic
        self.msgtype = msgtype
        self.stamped = stamped
        self.offered_qos_yaml = offered_qos_yaml
        self.type_hash = type_hash
        self.count = 0


class Ros2McapWriter:
    """Write serialized ROS 2 messages into a new MCAP file; use as a context manager.

    Args:
        path: file to create; it must not exist.
        chunk_size: uncompressed bytes per chunk.
        compression: "zstd", "lz4" or "none".
        flush_interval_s: longest log-time span kept unwritten in memory.
        bag_metadata: also write rosbag2's ``metadata.yaml`` beside the file at close
            (never over an existing one).

    Raises:
        RecordingError: the file exists or cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        flush_interval_s: float = 1.0,
        bag_metadata: bool = False,
    ) -> None:
        self.path = Path(path)
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE}
        if compression not in kinds:
            msg = f"{self.path}: compression {compression!r} unknown, use one of {sorted(kinds)}"
            raise RecordingError(msg)
        try:
            self._file: BinaryIO | None = open(self.path, "xb")  # closed in close()
        except FileExistsError:
            msg = f"{self.path}: file exists, refusing to overwrite it"
            raise RecordingError(msg) from None
        except OSError as exc:
            msg = f"{self.path}: cannot create recording: {exc.strerror}"
            raise RecordingError(msg) from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=kinds[compression])
        self._writer.start(
            profile="ros2", library=f"cosim-tbi ros_nodes; mcap-python {version('mcap')}"
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, ChannelInfo] = {}
        self.message_count = 0
        self.failed: str | None = None
        self._flush_ns = int(flush_interval_s * 1e9)
        self._flushed_at: int | None = None
        self._bag_metadata = bag_metadata
        self._first_ns: int | None = None
        self._last_ns = 0
        self._chunk_size = int(chunk_size)
        self._blocks = _BlockAppender.attach(self._writer)
        if self._blocks is None:
            logger.warning("mcap %s: no chunk builder to append blocks to; writing message by "
                           "message (slower)", version("mcap"))
        # messages accepted but not yet in the chunk (see the module docstring)
        self._channel_ids: list[int] = []
        self._sequences: list[int] = []
        self._log_times: list[int] = []
        self._publish_times: list[int] = []
        self._payloads: list[bytes] = []
        self._pending_bytes = 0

    @property
    def channels(self) -> dict[str, ChannelInfo]:
        """Registered topics by name."""
        return self._channels

    def add_channel(
        self, topic: str, msgtype: str, *, offered_qos_yaml: str = "", type_hash: str = ""
    ) -> ChannelInfo:
        """Register ``topic`` (once) with its type, offered QoS YAML and type hash."""
        if topic in self._channels:
            return self._channels[topic]
        msgtype = normalize_type(msgtype)
        if msgtype not in self._schemas:
            definition = schema_text(msgtype).encode()
            self._schemas[msgtype] = self._writer.register_schema(msgtype, "ros2msg", definition)
        metadata = {"offered_qos_profiles": offered_qos_yaml, "topic_type_hash": type_hash}
        cid = self._writer.register_channel(topic, "cdr", self._schemas[msgtype], metadata)
        info = ChannelInfo(cid, topic, msgtype, leading_stamp(msgtype), offered_qos_yaml,
                           type_hash)
        self._channels[topic] = info
        return info

    def write(self, channel: ChannelInfo, data: bytes, log_time_ns: int) -> None:
        """Append one CDR message; publish time is its header stamp when it has one.

        After a failed write (see :attr:`failed`) messages are dropped.
        """
        if self.failed is not None:
            return
        publish = log_time_ns
        if channel.stamped and len(data) >= 12:  # header_stamp_ns, inlined
            sec, nsec = (_LE_STAMP if data[1] & 1 else _BE_STAMP).unpack_from(data, 4)
            publish = sec * 1_000_000_000 + nsec
        try:
            if self._blocks is None:
                self._writer.add_message(channel.channel_id, log_time=log_time_ns, data=data,
                                         publish_time=publish, sequence=channel.count)
            else:
                self._channel_ids.append(channel.channel_id)
                self._sequences.append(channel.count)
                self._log_times.append(log_time_ns)
                self._publish_times.append(publish)
                self._payloads.append(data)
                self._pending_bytes += MESSAGE_HEAD.itemsize + len(data)
                if self._pending_bytes + self._blocks.chunk_bytes > self._chunk_size:
                    self._append_pending()
                    self._blocks.finalize_if_full()
            if log_time_ns > self._last_ns:
                self._last_ns = log_time_ns
            if self._flushed_at is None:
                self._flushed_at = self._first_ns = log_time_ns
            elif log_time_ns - self._flushed_at >= self._flush_ns:
                self._append_pending()
                self._writer.flush()
                self._flushed_at = log_time_ns
        except OSError as exc:
            self._fail(exc)
            return
        channel.count += 1
        self.message_count += 1

    def _append_pending(self) -> None:
        """The messages accepted so far into the chunk in progress, as one block."""
        if not self._payloads or self._blocks is None:
            return
        self._blocks.append(self._channel_ids, self._sequences, self._log_times,
                            self._publish_times, self._payloads)
        self._channel_ids, self._sequences, self._log_times = [], [], []
        self._publish_times, self._payloads = [], []
        self._pending_bytes = 0

    def _fail(self, exc: OSError) -> None:
        self.failed = (f"{self.path}: write failed after {self.message_count} messages: "
                       f"{exc.strerror or exc}")
        logger.error("%s", self.failed)

    def close(self) -> None:
        """Write the summary and indexes and close the file (idempotent)."""
        if self._file is None:
            return
        info = self.bag_info()
        try:
            if self.failed is None:
                self._append_pending()
                self._writer.add_metadata(
                    "rosbag2", {"serialized_metadata": yaml.safe_dump(info, sort_keys=False)}
                )
                self._writer.finish()
        except OSError as exc:
            self._fail(exc)
        finally:
            try:
                self._file.close()
            except OSError as exc:  # the buffered tail could not be written
                if self.failed is None:
                    self._fail(exc)
            self._file = None
        if self.failed is None:
            logger.info("%s: closed with %d messages", self.path, self.message_count)
            if self._bag_metadata:
                self._write_bag_metadata(info)

    def bag_info(self) -> dict[str, Any]:
        """rosbag2's bag information (metadata version 9) of what was written so far."""
        start = self._first_ns or 0
        duration = max(0, self._last_ns - start) if self._first_ns is not None else 0
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": c.topic,
                        "type": c.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": yaml.safe_load(c.offered_qos_yaml or "[]")
                        or [],
                        "type_description_hash": c.type_hash,
                    },
                    "message_count": c.count,
                }
                for c in self._channels.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self.message_count,
                }
            ],
            "custom_data": {},
            "ros_distro": "jazzy",
        }

    def _write_bag_metadata(self, info: dict[str, Any]) -> None:
        target = self.path.with_name("metadata.yaml")
        text = yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
        try:
            with target.open("x") as f:
                f.write(text)
        except FileExistsError:
            logger.warning("%s exists; rosbag2 metadata not written", target)
        except OSError as exc:
            logger.warning("%s: rosbag2 metadata not written: %s", target, exc.strerror)

    def __enter__(self) -> Ros2McapWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
