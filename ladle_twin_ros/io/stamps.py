"""builtin_interfaces/Time stamps as seconds and back, and a serialized message's header stamp.

Apart from the bag code on purpose: every node needs these, and importing rosbags and mcap for
them would cost each node process a few tenths of a second of start-up.
"""

from __future__ import annotations

import datetime
import math
import struct
from typing import Any

from ladle_twin_ros.core.validation import InputError

# s: a stamp from here on (2001-09-09) is a date of the plant's clock; before it, a bag's own
# time from 0 (a synthetic or re-stamped bag), which says nothing of when the charge was
WALL_CLOCK_FROM = 1e9


def stamp_date(seconds: float) -> datetime.datetime | None:
    """A stamp as a UTC date, or None for one that is no date (:data:`WALL_CLOCK_FROM`)."""
    return datetime.datetime.fromtimestamp(seconds, datetime.UTC) if seconds >= WALL_CLOCK_FROM else None


def stamp_seconds(stamp: Any) -> float:
    """Seconds of a builtin_interfaces/Time (rclpy's or a decoded bag message's)."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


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
        raise InputError(f"not a CDR message with a header ({len(raw)} bytes)")
    sec, nanosec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return float(sec + nanosec * 1e-9)
