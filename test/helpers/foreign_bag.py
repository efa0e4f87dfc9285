"""Bags made another way than this project's writer: the `mcap` + `mcap-ros2-support` packages
(not rosbags), resolved topic names, receive-time log stamps, as a ROS 2 recorder writes them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from mcap_ros2.writer import Writer

from ladle_twin_ros.io.bag import read_messages
from ladle_twin_ros.resources import msg_dir

# the dependencies of the input messages, in ROS 2's concatenated .msg format
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_TIME = "int32 sec\nuint32 nanosec\n"
_SEP = "=" * 80


def ros2msg_definition(typename: str) -> str:
    """``pkg/msg/Name`` -> the definition a ROS 2 recorder stores: the .msg text, then each
    dependency after a separator line and ``MSG: pkg/Name``."""
    own = (msg_dir() / f"{typename.rpartition('/')[2]}.msg").read_text(encoding="utf-8")
    return (f"{own}\n{_SEP}\nMSG: std_msgs/Header\n{_HEADER}\n{_SEP}\nMSG: builtin_interfaces/Time\n{_TIME}")


def _as_dict(msg: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in msg.__dataclass_fields__:
        if name == "__msgtype__":
            continue
        value = getattr(msg, name)
        out[name] = _as_dict(value) if hasattr(value, "__dataclass_fields__") else value
    return out


def _shifted(message: dict[str, Any], offset_ns: int) -> dict[str, Any]:
    if offset_ns and "header" in message:
        stamp = message["header"]["stamp"]
        total = stamp["sec"] * 1_000_000_000 + stamp["nanosec"] + offset_ns
        message["header"]["stamp"] = {"sec": total // 1_000_000_000, "nanosec": total % 1_000_000_000}
    return message


def _input_records(src: Path, prefix: str, rng: np.random.Generator, receive_delay_s: float,
                   drop_topics: tuple[str, ...], offset_ns: int = 0) -> list[tuple[int, str, str, dict[str, Any]]]:
    records = []
    for item in read_messages(src):
        relative = item.topic.lstrip("/")
        if not relative.startswith("crane/") or relative in drop_topics:
            continue
        delay = int(rng.uniform(0.0, receive_delay_s) * 1e9)
        records.append((item.stamp_ns + offset_ns + delay, f"{prefix}/{relative}", item.msgtype,
                        _shifted(_as_dict(item.message), offset_ns)))
    return records


def _write(records: list[tuple[int, str, str, dict[str, Any]]], dst: Path,
           extra: list[tuple[str, str, str, dict[str, Any]]] | None = None) -> Path:
    records.sort(key=lambda r: r[0])
    dst.parent.mkdir(parents=True, exist_ok=True)
    with dst.open("wb") as stream:
        writer = Writer(stream)
        schemas: dict[str, Any] = {}
        first = records[0][0] if records else 0
        for topic, typename, definition, message in extra or []:
            schema = writer.register_msgdef(typename, definition)
            writer.write_message(topic, schema, message, log_time=first, publish_time=first)
        for log_ns, topic, typename, message in records:
            if typename not in schemas:
                schemas[typename] = writer.register_msgdef(typename, ros2msg_definition(typename))
            writer.write_message(topic, schemas[typename], message, log_time=log_ns, publish_time=log_ns)
        writer.finish()
    return dst


def write_foreign_copy(src: Path, dst: Path, namespace: str = "", receive_delay_s: float = 0.004,
                       seed: int = 0, drop_topics: tuple[str, ...] = (),
                       extra: list[tuple[str, str, str, dict[str, Any]]] | None = None,
                       start_s: float = -math.inf, outage_s: tuple[float, float] | None = None) -> Path:
    """Copy the inputs of ``src`` (any of this project's bags) to the bare MCAP file ``dst``
    with the independent writer: topics as ``<namespace>/crane/...``, header stamps unchanged,
    log time = stamp + a random receive delay in [0, receive_delay_s) (so the log order is not
    the stamp order), zstd chunks with CRCs. ``extra``: (topic, type, definition, message dict)
    written once at the start. ``start_s``: only the messages stamped from then on (a recording
    begun mid-charge); ``outage_s``: none stamped in that span (the PLC away)."""
    rng = np.random.default_rng(seed)
    records = _input_records(src, namespace.rstrip("/"), rng, receive_delay_s, drop_topics)
    away = (math.inf, -math.inf) if outage_s is None else outage_s
    return _write([r for r in records if r[0] >= start_s * 1e9 and not away[0] * 1e9 <= r[0] < away[1] * 1e9],
                  dst, extra)


def write_foreign_shift(srcs: list[Path], dst: Path, gap_s: float = 1.0, seed: int = 0) -> tuple[Path, list[float]]:
    """The charges of ``srcs`` back to back in one bare MCAP file (as the independent writer
    above writes them), each ``gap_s`` after the last sample of the one before, stamps shifted:
    an abrupt splice from an empty ladle at full tilt to the next full one. Returns the file
    and each charge's time offset (s)."""
    rng = np.random.default_rng(seed)
    records: list[tuple[int, str, str, dict[str, Any]]] = []
    offsets = []
    offset_ns = 0
    for src in srcs:
        offsets.append(offset_ns * 1e-9)
        part = _input_records(src, "", rng, 0.004, (), offset_ns)
        records += part
        offset_ns = max(r[0] for r in part) + round(gap_s * 1e9)
    return _write(records, dst), offsets
