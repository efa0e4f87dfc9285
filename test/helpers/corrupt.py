"""Write a damaged copy of a charge bag: a gap, NaN angles, inf load cells, stamps going back."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ladle_twin_ros.io.bag import BagWriter, read_messages


def write_damaged(src: Path, dst: Path, gap_s: tuple[float, float], nan_angle_every: int,
                  inf_cell_every: int, backwards_every: int, backwards_s: int) -> None:
    with BagWriter(dst) as writer:
        for k, item in enumerate(read_messages(src)):
            msg, stamp = item.message, item.stamp_ns
            if gap_s[0] * 1e9 < stamp < gap_s[1] * 1e9:
                continue
            if item.topic.endswith("crane/ladle_angle") and k % nan_angle_every == 0:
                msg.angle = math.nan
            if item.topic.endswith("crane/load_cells") and k % inf_cell_every == 0:
                msg.aux_hoist_kg = math.inf
            if item.topic.endswith("crane/load_cells") and k % backwards_every == 0:
                msg.header.stamp.sec = max(0, msg.header.stamp.sec - backwards_s)
            writer.write(item.topic, item.msgtype, stamp, msg)


def write_modified(src: Path, dst: Path, change: Callable[[str, Any], None]) -> Path:
    """A copy of ``src`` with ``change(topic, message)`` applied to every message."""
    with BagWriter(dst) as writer:
        for item in read_messages(src):
            change(item.topic, item.message)
            writer.write(item.topic, item.msgtype, item.stamp_ns, item.message)
    return dst
