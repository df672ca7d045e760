"""Message definitions as rosbag2 stores them in MCAP schemas, and message classes by type name.

rosbag2's ``ros2msg`` schema is the type's ``.msg`` text followed by the text of every type it
depends on, each introduced by a line of 80 ``=`` and ``MSG: pkg/Type``. The ``.msg`` files are
read from the installed ROS packages (``share/<pkg>/msg/<Type>.msg`` under each prefix of
AMENT_PREFIX_PATH and the Python prefix), the same local source rosbag2 uses; their fields are
parsed with rosbags' msg parser to find the dependencies.
"""

from __future__ import annotations

import importlib
import os
import sys
from functools import lru_cache
from pathlib import Path

from rosbags.typesys import get_types_from_msg
from rosbags.typesys.base import Nodetype

from ros_nodes.errors import RosGraphError

SEPARATOR = "=" * 80


def split_type(msgtype: str) -> tuple[str, str]:
    """``'sensor_msgs/msg/Imu'`` or ``'sensor_msgs/Imu'`` -> ``('sensor_msgs', 'Imu')``."""
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise RosGraphError(f"message type {msgtype!r} is not of the form pkg/msg/Type")


def normalize_type(msgtype: str) -> str:
    """Canonical ``pkg/msg/Type`` spelling."""
    pkg, name = split_type(msgtype)
    return f"{pkg}/msg/{name}"


def _prefixes() -> list[Path]:
    env = os.environ.get("AMENT_PREFIX_PATH", "")
    return [Path(p) for p in env.split(os.pathsep) if p] + [Path(sys.prefix)]


def msg_file(msgtype: str) -> Path:
    """Path of the installed ``.msg`` file of ``msgtype``."""
    pkg, name = split_type(msgtype)
    for prefix in _prefixes():
        path = prefix / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    searched = ", ".join(str(p / "share" / pkg / "msg") for p in _prefixes())
    raise RosGraphError(f"no definition {name}.msg of {msgtype!r} found in {searched}")


def _dependencies(msgtype: str, text: str) -> list[str]:
    fields = get_types_from_msg(text, normalize_type(msgtype))[normalize_type(msgtype)][1]
    deps: list[str] = []
    for _, desc in fields:
        node, value = desc
        while node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            node, value = value[0]
        if node == Nodetype.NAME:
            deps.append(str(value))
    return deps


@lru_cache(maxsize=256)
def schema_text(msgtype: str) -> str:
    """The concatenated ``ros2msg`` definition of ``msgtype`` with all its dependencies."""
    root = normalize_type(msgtype)
    text = msg_file(root).read_text()
    parts = [text.rstrip("\n")]
    seen = {root}
    stack = list(reversed(_dependencies(root, text)))
    while stack:
        dep = normalize_type(stack.pop())
        if dep in seen:
            continue
        seen.add(dep)
        dep_text = msg_file(dep).read_text()
        pkg, name = split_type(dep)
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{dep_text.rstrip(chr(10))}")
        stack.extend(reversed(_dependencies(dep, dep_text)))
    return "\n".join(parts) + "\n"


def leading_stamp(msgtype: str) -> bool:
    """True when the CDR payload starts with a Time (a Header's stamp or a bare Time field)."""
    root = normalize_type(msgtype)
    fields = get_types_from_msg(msg_file(root).read_text(), root)[root][1]
    if not fields:
        return False
    node, value = fields[0][1]
    return node == Nodetype.NAME and value in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``msgtype`` (``pkg.msg.Type``), imported on demand."""
    pkg, name = split_type(msgtype)
    try:
        module = importlib.import_module(f"{pkg}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError):
        msg = f"message type {msgtype!r}: Python module {pkg}.msg with class {name} not found"
        raise RosGraphError(msg) from None
