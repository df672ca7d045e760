"""Blocks of same-layout messages into an ``mcap.writer.Writer`` chunk in one numpy operation.

mcap's Python writer builds every Message record and every message-index entry with a few
``struct.pack`` calls (about 40 us a message): 11.5 million sensor messages of a traffic day
took most of its time there. Sensor messages of one channel differ only in their stamp and
values, so a block of n of them is one structured numpy array: a template record repeated,
the sequence, log and publish times, the header stamp and the values written column-wise,
then appended to the chunk as bytes. The message index of the chunk is kept as arrays and
written in one piece too. Chunk compression, chunk indexes, statistics and the summary stay
the Writer's own (:class:`BulkChunkBuilder` replaces its chunk builder and keeps its
interface), so the file is a standard MCAP (read by mcap, rosbags and ``ros2 bag``; tested
message by message against the Writer's own path).

The Writer's chunk builder and statistics are name-mangled private attributes
(``_Writer__chunk_builder``, ``_Writer__statistics``) of mcap 1.x; :func:`attach` checks that
they are there and refuses otherwise, so a changed mcap fails loudly, never silently.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim.shm.errors import ShmError
from ros_nodes.mcap_records import (
    HEAD_FORMATS,
    HEAD_NAMES,
    HEAD_OFFSETS,
    HEAD_SIZE,
    ArrayIndex,
)

__all__ = ["BulkChunkBuilder", "attach", "message_dtype"]

def message_dtype(payload_size: int, fields: dict[str, tuple[str, int]]) -> np.dtype:
    """Packed dtype of one Message record whose payload (``payload_size`` bytes) has
    ``fields`` (name -> (numpy format, byte offset in the payload)) patched per message."""
    names, formats, offsets = list(HEAD_NAMES), list(HEAD_FORMATS), list(HEAD_OFFSETS)
    for name, (fmt, off) in fields.items():
        names.append(name)
        formats.append(fmt)
        offsets.append(HEAD_SIZE + off)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": HEAD_SIZE + payload_size})  # fmt: skip


class BulkChunkBuilder:
    """Drop-in for ``mcap._chunk_builder.ChunkBuilder`` with :meth:`add_block`."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.record_writer = inner.record_writer
        self.message_indices: dict[int, Any] = {}
        self.message_start_time = 0
        self.message_end_time = 0
        self.num_messages = 0

    @property
    def count(self) -> int:
        return self.record_writer.count

    def end(self) -> bytes:
        return self.record_writer.end()

    def add_channel(self, channel: Any) -> None:
        channel.write(self.record_writer)

    def add_schema(self, schema: Any) -> None:
        schema.write(self.record_writer)

    def add_message(self, message: Any) -> None:  # the Writer's own one-message path
        self._times(message.log_time, message.log_time)
        idx = self._index(message.channel_id)
        idx.parts.append(np.array([[message.log_time, self.count]], dtype=np.uint64))
        self.num_messages += 1
        message.write(self.record_writer)

    def _index(self, channel_id: int) -> ArrayIndex:
        idx = self.message_indices.get(channel_id)
        if idx is None:
            idx = self.message_indices[channel_id] = ArrayIndex(channel_id)
        return idx

    def _times(self, first: int, last: int) -> None:
        if self.num_messages == 0:
            self.message_start_time, self.message_end_time = first, last
        else:
            self.message_start_time = min(self.message_start_time, first)
            self.message_end_time = max(self.message_end_time, last)

    def add_block(self, records: NDArray) -> None:
        """Append Message ``records`` (a :func:`message_dtype` array of one channel, times
        ascending) to the chunk."""
        n = records.size
        if n == 0:
            return
        log_time = records["log_time"]
        offsets = self.count + records.dtype.itemsize * np.arange(n, dtype=np.uint64)
        self._index(int(records["channel"][0])).parts.append(
            np.stack([log_time.astype(np.uint64), offsets], axis=1))  # fmt: skip
        self._times(int(log_time.min()), int(log_time.max()))
        self.num_messages += n
        self.record_writer.write(records.tobytes())

    def reset(self) -> None:
        self.message_indices.clear()
        self.message_start_time = 0
        self.message_end_time = 0
        self.record_writer.end()
        self.num_messages = 0


class BulkWriter:
    """An mcap Writer whose chunk builder takes blocks (see the module docstring)."""

    def __init__(self, writer: Any) -> None:
        try:
            inner = writer._Writer__chunk_builder
            self._stats = writer._Writer__statistics
            self._finalize = writer._Writer__maybe_finalize_chunk
        except AttributeError:
            raise ShmError("mcap: this version's Writer has no chunk builder to write blocks "
                           "into (mcap 1.x expected)") from None  # fmt: skip
        if inner is None:
            raise ShmError("mcap: bulk writing needs a chunked Writer")
        self.chunks = BulkChunkBuilder(inner)
        writer._Writer__chunk_builder = self.chunks

    def add_block(self, records: NDArray, max_bytes: int) -> None:
        """Append ``records`` of one channel, in pieces of at most ``max_bytes`` per chunk."""
        n = records.size
        if n == 0:
            return
        cid = int(records["channel"][0])
        st = self._stats
        t = records["log_time"]
        if st.message_count == 0:
            st.message_start_time = int(t[0])
        else:
            st.message_start_time = min(st.message_start_time, int(t[0]))
        st.message_end_time = max(st.message_end_time, int(t[-1]))
        st.channel_message_counts[cid] += n
        st.message_count += n
        step = max(1, max_bytes // records.dtype.itemsize)
        for k in range(0, n, step):
            self.chunks.add_block(records[k : k + step])
            self._finalize()


def attach(writer: Any) -> BulkWriter:
    """Bulk writing for ``writer`` (an ``mcap.writer.Writer`` before its first message)."""
    return BulkWriter(writer)
