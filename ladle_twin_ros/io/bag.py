"""rosbag2 bags (MCAP or sqlite3) with the twin's messages, through rosbags.

The typestore is ROS 2 Jazzy's plus ``ladle_twin_msgs`` registered from the same
``.msg`` text that rosidl built, so rosbags' RIHS01 hashes equal rosidl's and the
bags open in any ROS 2 tool.
"""

from __future__ import annotations

import contextlib
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ladle_twin_ros.resources import MSG_PACKAGE, msg_dir

MESSAGE_NAMES = (
    "HoistCommand",
    "LoadCells",
    "LadleAngle",
    "JointFriction",
    "PourState",
    "WeightComparison",
)


MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagError(Exception):
    """A bag that cannot be read: missing, not a rosbag2 bag, corrupt or foreign."""


def msgtype(name: str) -> str:
    return f"{MSG_PACKAGE}/msg/{name}"


@cache
def _twin_types() -> dict[str, Any]:
    folder = msg_dir()
    types: dict[str, Any] = {}
    for name in MESSAGE_NAMES:
        text = (folder / f"{name}.msg").read_text(encoding="utf-8")
        types.update(get_types_from_msg(text, msgtype(name)))
    return types


def _new_store(extra: dict[str, Any] | None = None) -> Typestore:
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(_twin_types())
    if extra:
        store.register(extra)
    return store


@cache
def typestore() -> Typestore:
    """Jazzy's typestore with every ladle_twin_msgs message registered."""
    return _new_store()


def split_stamp(time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time for ``time_s`` seconds."""
    sec = math.floor(time_s)
    nanosec = round((time_s - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return int(sec), int(nanosec)


def cdr_header_stamp(raw: bytes) -> float:
    """The header stamp (s) of a serialized message that starts with std_msgs/Header, read from
    its CDR bytes (4-byte encapsulation, then int32 sec, uint32 nanosec), for code that only
    passes messages on and need not deserialize them."""
    if len(raw) < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not a CDR message with a header ({len(raw)} bytes)")
    sec, nanosec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return float(sec + nanosec * 1e-9)


def ros_header(time_s: float, frame_id: str) -> Any:
    """A rosbags std_msgs/Header stamped at ``time_s`` (s)."""
    store = typestore()
    sec, nanosec = split_stamp(time_s)
    stamp = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return store.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    stamp_ns: int
    """Log time (receive time) in the bag, ns."""
    message: Any


def _open(path: Path) -> Reader:
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for bad input
        hint = ""
        if path.is_dir() and not (path / "metadata.yaml").exists() and any(path.glob("*.mcap")):
            hint = "; the folder has no metadata.yaml: give the .mcap file itself"
        elif _cut_mcap(path):
            hint = "; the MCAP file is truncated (no footer: was the recording cut off?)"
        raise BagError(f"{path}: not a readable rosbag2 bag ({exc}){hint}") from exc
    return reader


def _cut_mcap(path: Path) -> bool:
    """An MCAP file that starts as one but does not end with the magic bytes."""
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    for file in files:
        with contextlib.suppress(OSError), file.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
            stream.seek(max(0, file.stat().st_size - len(MCAP_MAGIC)))
            if head == MCAP_MAGIC and stream.read() != MCAP_MAGIC:
                return True
    return False


def bag_topics(path: Path) -> dict[str, str]:
    """The bag's topics and their message types."""
    reader = _open(path)
    try:
        return {conn.topic: conn.msgtype for conn in reader.connections}
    finally:
        reader.close()


def read_messages(path: Path, topics: set[str] | None = None) -> Iterator[BagMessage]:
    """Messages of ``path`` (a rosbag2 folder or a bare ``.mcap`` file) on ``topics`` (all when
    None), in log-time order, decoded with the bag's own definitions.

    Types the bag defines that the twin does not know are registered from the
    bag's message definitions, so foreign or older bags still decode.
    """
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:  # rosbags reads *every* connection for an empty list
            return
        store = _store_for(reader)
        for conn, stamp, raw in reader.messages(connections=conns):
            try:
                msg = store.deserialize_cdr(raw, conn.msgtype)
            except Exception as exc:
                raise BagError(
                    f"{path}: message on {conn.topic} at {stamp} ns does not decode "
                    f"as {conn.msgtype} ({exc})"
                ) from exc
            yield BagMessage(conn.topic, conn.msgtype, stamp, msg)
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f"{path}: corrupt bag ({exc})") from exc
    finally:
        reader.close()


def _store_for(reader: Reader) -> Typestore:
    base = typestore()
    extra: dict[str, Any] = {}
    for conn in reader.connections:
        if conn.msgtype in base.types:
            continue
        if conn.msgdef.data:
            extra.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    return _new_store(extra) if extra else base


class BagWriter:
    """Write twin messages to a new rosbag2 bag (MCAP by default, as Jazzy does)."""

    def __init__(self, path: Path, storage: str = "mcap") -> None:
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}.get(storage)
        if plugin is None:
            raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
        self._store = typestore()
        self._writer = Writer(path, version=9, storage_plugin=plugin)
        self._conns: dict[str, Any] = {}
        self._writer.open()

    def write(self, topic: str, msgtype_name: str, stamp_ns: int, message: Any) -> None:
        self.write_raw(topic, msgtype_name, stamp_ns, bytes(self._store.serialize_cdr(message, msgtype_name)))

    def write_raw(self, topic: str, msgtype_name: str, stamp_ns: int, data: bytes) -> None:
        """Write already CDR-serialised bytes (e.g. from an rclpy raw subscription)."""
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype_name, typestore=self._store)
            self._conns[topic] = conn
        self._writer.write(conn, stamp_ns, data)

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
