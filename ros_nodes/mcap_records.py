"""MCAP Message and MessageIndex records as numpy arrays, for writers that add messages in
blocks (the ROS recorder's ``ros_nodes.mcap_writer`` and SHM's ``cosim.shm.mcap_bulk``).

Layouts from the MCAP specification (https://mcap.dev/spec, "Message" op 0x05 and "Message
Index" op 0x07), little endian and packed: a Message record is opcode (1 byte), record length
(8), channel id (2), sequence (4), log time (8), publish time (8), then the payload; a
Message Index lists (log time, offset in the chunk's records) pairs of 8 + 8 bytes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

MESSAGE_OPCODE = 0x05
MESSAGE_INDEX_OPCODE = 0x07
HEAD_NAMES = ("op", "length", "channel", "sequence", "log_time", "publish_time")
HEAD_FORMATS = ("u1", "<u8", "<u2", "<u4", "<u8", "<u8")
HEAD_OFFSETS = (0, 1, 9, 11, 15, 23)
HEAD_SIZE = 31
"""Bytes of a Message record before its payload."""

MESSAGE_HEAD = np.dtype({
    "names": list(HEAD_NAMES), "formats": list(HEAD_FORMATS), "offsets": list(HEAD_OFFSETS),
    "itemsize": HEAD_SIZE,
})  # fmt: skip
"""A Message record's head alone (the payload follows it in the chunk)."""


class ArrayIndex:
    """One channel's message index in the chunk in progress: (log time, offset) arrays,
    written in one piece (in place of mcap's MessageIndex, which packs every entry)."""

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.parts: list[NDArray[np.uint64]] = []

    def write(self, stream: Any) -> None:
        """Write the record to mcap's record writer ``stream`` (``start_record``, ...)."""
        pairs = np.concatenate(self.parts) if self.parts else np.zeros((0, 2), np.uint64)
        stream.start_record(MESSAGE_INDEX_OPCODE)
        stream.write2(self.channel_id)
        stream.write4(pairs.shape[0] * 16)
        stream.write(pairs.astype("<u8").tobytes())
        stream.finish_record()
