"""rosbag2 bags (MCAP or sqlite3) with the twin's messages: read through rosbags, MCAP written
with the ``mcap`` library (chunk and data CRCs, small chunks).

The typestore is ROS 2 Jazzy's plus ``ladle_twin_msgs`` registered from the same
``.msg`` text that rosidl built, so rosbags' RIHS01 hashes equal rosidl's and the
bags open in any ROS 2 tool. A recording cut off by a crash (no MCAP footer, no
metadata.yaml) is read up to its last complete chunk, with a warning.
"""

from __future__ import annotations

import contextlib
import logging
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.stamps import split_stamp
from ladle_twin_ros.resources import MSG_PACKAGE, msg_dir
from ladle_twin_ros.topics import MESSAGE_TYPES

# the contract's own messages (ladle_twin_msgs), by name
MESSAGE_NAMES = tuple(sorted({t.rpartition("/")[2] for t in MESSAGE_TYPES.values()
                              if t.startswith(MSG_PACKAGE + "/")}))


MCAP_MAGIC = b"\x89MCAP0\r\n"
# A recorder killed mid-run loses at most the chunk it was filling: 64 KiB is ~6 s of a replay's
# outputs (joint states, pours, comparisons, friction, diagnostics), against 1 MiB in rosbags.
RECORD_CHUNK_BYTES = 64 * 1024
LOG = logging.getLogger(__name__)
_warned: set[str] = set()


def _warn_once(message: str) -> None:
    """A bag is opened more than once by one command (topics, then messages): say it once."""
    if message not in _warned:
        _warned.add(message)
        LOG.warning(message)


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


def _mcap_file(path: Path) -> Path | None:
    """The MCAP file of a bare ``.mcap`` path or of a folder holding exactly one."""
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap")) if path.is_dir() else []
    return files[0] if len(files) == 1 else None


def _cut_mcap(file: Path) -> bool:
    """An MCAP file that starts as one but does not end with the magic bytes (no footer)."""
    with contextlib.suppress(OSError), file.open("rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        stream.seek(max(0, file.stat().st_size - len(MCAP_MAGIC)))
        return head == MCAP_MAGIC and stream.read() != MCAP_MAGIC
    return False


def _readable_path(path: Path) -> tuple[Path, bool]:
    """What to open and whether it must be salvaged: a folder without metadata.yaml (a recording
    whose writer never closed) is read through its .mcap file; a truncated MCAP is salvaged."""
    file = _mcap_file(path)
    if file is None:
        return path, False
    if path.is_dir() and not (path / "metadata.yaml").exists():
        _warn_once(f"{path}: no metadata.yaml (was the recording cut off?): reading {file.name} itself")
        path = file
    return path, _cut_mcap(file)


def _open(path: Path) -> Reader:
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for bad input
        raise BagError(f"{path}: not a readable rosbag2 bag ({exc})") from exc
    return reader


@dataclass(frozen=True)
class _Salvaged:
    topics: dict[str, str]
    schemas: dict[str, str]  # message type -> definition (ros2msg)
    messages: list[tuple[str, str, int, bytes]]  # topic, type, log time ns, CDR bytes


def _salvage(file: Path) -> _Salvaged:
    """The complete chunks of an MCAP file cut off by a crash, CRCs checked."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[tuple[str, str, int, bytes]] = []
    good_until = 0
    with file.open("rb") as stream:
        reader = StreamReader(stream, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    channel = channels[record.channel_id]
                    messages.append((channel.topic, schemas[channel.schema_id].name, record.log_time,
                                     bytes(record.data)))
                good_until = stream.tell()
            raise EOFError("no footer")  # the records ended cleanly, but where no footer follows
        except Exception as exc:  # where the file was cut: a record or chunk runs past its end
            cause = " ".join(str(exc).split()) or type(exc).__name__
            if not messages:
                raise BagError(f"{file}: truncated MCAP ({cause}) without one complete chunk: "
                               "nothing to read") from exc
            lost = file.stat().st_size - good_until
            what = (f"the last {lost} bytes (a chunk cut off while it was written) are lost" if lost > 0 else
                    "it ends after a complete record: what its writer had not written yet is lost")
            _warn_once(f"{file}: truncated MCAP ({cause}): read {len(messages)} messages from its "
                       f"complete chunks, up to {max(m[2] for m in messages) * 1e-9:.1f} s; {what}")
    messages.sort(key=lambda m: m[2])
    types = {schemas[c.schema_id].name: schemas[c.schema_id].data.decode("utf-8") for c in channels.values()}
    return _Salvaged({c.topic: schemas[c.schema_id].name for c in channels.values()}, types, messages)


def bag_topics(path: Path) -> dict[str, str]:
    """The bag's topics and their message types."""
    path, cut = _readable_path(path)
    if cut:
        return _salvage(_mcap_file(path) or path).topics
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
    path, cut = _readable_path(path)
    if cut:
        yield from _read_salvaged(_salvage(_mcap_file(path) or path), path, topics)
        return
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:  # rosbags reads *every* connection for an empty list
            return
        store = _store_for({c.msgtype: c.msgdef.data for c in reader.connections})
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = _decode(store, raw, conn.msgtype, path, conn.topic, stamp)
            yield BagMessage(conn.topic, conn.msgtype, stamp, msg)
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f"{path}: corrupt bag ({exc})") from exc
    finally:
        reader.close()


def _read_salvaged(salvaged: _Salvaged, path: Path, topics: set[str] | None) -> Iterator[BagMessage]:
    store = _store_for(salvaged.schemas)
    for topic, typename, stamp, raw in salvaged.messages:
        if topics is None or topic in topics:
            yield BagMessage(topic, typename, stamp, _decode(store, raw, typename, path, topic, stamp))


def _decode(store: Typestore, raw: bytes, typename: str, path: Path, topic: str, stamp: int) -> Any:
    try:
        return store.deserialize_cdr(raw, typename)
    except Exception as exc:
        raise BagError(f"{path}: message on {topic} at {stamp} ns does not decode as {typename} "
                       f"({exc})") from exc


def _store_for(definitions: dict[str, str]) -> Typestore:
    """The typestore plus the types a bag defines that it lacks (from their definitions)."""
    base = typestore()
    extra: dict[str, Any] = {}
    for typename, text in definitions.items():
        if typename not in base.types and text:
            extra.update(get_types_from_msg(text, typename))
    return _new_store(extra) if extra else base


class BagWriter:
    """Write twin messages to a new rosbag2 bag: MCAP by default, as Jazzy does (a folder with
    ``<name>.mcap`` and ``metadata.yaml``), or sqlite3 (through rosbags).

    MCAP chunks carry CRCs (rosbags writes CRC 0, so a flipped bit read back silently) and are
    written to disk as each fills; metadata.yaml is written on close, as rosbag2 does."""

    def __init__(self, path: Path, storage: str = "mcap") -> None:
        if storage not in ("mcap", "sqlite3"):
            raise InputError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
        self._store = typestore()
        self._path = path
        self._topics: dict[str, tuple[int, str]] = {}  # topic -> (channel or connection, type)
        self._schemas: dict[str, int] = {}
        self._counts: Counter[str] = Counter()
        self._first, self._last = 2**63 - 1, 0
        self._rosbags: Writer | None = None
        self._conns: dict[str, Any] = {}
        if storage == "sqlite3":
            self._rosbags = Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3)
            self._rosbags.open()
            return
        path.mkdir()  # FileExistsError: a bag is never written over
        self._file = (path / f"{path.name}.mcap").open("xb")
        self._flushed = 0  # file position handed to the OS
        self._mcap = McapWriter(self._file, chunk_size=RECORD_CHUNK_BYTES, compression=CompressionType.NONE,
                                enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile="ros2", library="ladle_twin_ros")

    def write(self, topic: str, msgtype_name: str, stamp_ns: int, message: Any) -> None:
        self.write_raw(topic, msgtype_name, stamp_ns, bytes(self._store.serialize_cdr(message, msgtype_name)))

    def write_raw(self, topic: str, msgtype_name: str, stamp_ns: int, data: bytes) -> None:
        """Write already CDR-serialised bytes (e.g. from an rclpy raw subscription)."""
        if self._rosbags is not None:
            conn = self._conns.get(topic)
            if conn is None:
                conn = self._rosbags.add_connection(topic, msgtype_name, typestore=self._store)
                self._conns[topic] = conn
            self._rosbags.write(conn, stamp_ns, data)
            return
        if topic not in self._topics:
            if msgtype_name not in self._schemas:
                text, _ = self._store.generate_msgdef(msgtype_name, ros_version=2)
                self._schemas[msgtype_name] = self._mcap.register_schema(msgtype_name, "ros2msg",
                                                                         text.encode("utf-8"))
            channel = self._mcap.register_channel(topic, "cdr", self._schemas[msgtype_name],
                                                  {"offered_qos_profiles": ""})
            self._topics[topic] = (channel, msgtype_name)
        self._mcap.add_message(self._topics[topic][0], stamp_ns, data, stamp_ns)
        if self._file.tell() != self._flushed:  # a chunk was completed: hand it to the OS now
            self._file.flush()
            self._flushed = self._file.tell()
        self._counts[topic] += 1
        self._first, self._last = min(self._first, stamp_ns), max(self._last, stamp_ns)

    def close(self) -> None:
        if self._rosbags is not None:
            self._rosbags.close()
            return
        self._mcap.finish()
        self._file.close()
        (self._path / "metadata.yaml").write_text(yaml.safe_dump(self._metadata(), sort_keys=False),
                                                  encoding="utf-8")

    def _metadata(self) -> dict[str, Any]:
        """rosbag2's metadata.yaml (version 9) for the MCAP file written."""
        count = sum(self._counts.values())
        start = self._first if count else 0
        duration = {"nanoseconds": self._last - start if count else 0}
        file = f"{self._path.name}.mcap"
        return {"rosbag2_bagfile_information": {
            "version": 9, "storage_identifier": "mcap", "duration": duration,
            "starting_time": {"nanoseconds_since_epoch": start}, "message_count": count,
            "topics_with_message_count": [
                {"message_count": self._counts[topic], "topic_metadata": {
                    "name": topic, "type": typename, "serialization_format": "cdr",
                    "offered_qos_profiles": [], "type_description_hash": self._store.hash_rihs01(typename)}}
                for topic, (_, typename) in self._topics.items()],
            "compression_format": "", "compression_mode": "", "relative_file_paths": [file],
            "files": [{"path": file, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": dict(duration), "message_count": count}],  # a copy: no YAML alias
            "custom_data": None, "ros_distro": "jazzy"}}

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
