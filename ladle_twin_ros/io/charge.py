"""A recorded charge read from a bag: tilt samples, load cells and hoist commands."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.io.bag import BagError, read_messages

FloatArray = NDArray[np.float64]

ANGLE_TOPIC = "crane/ladle_angle"
CELLS_TOPIC = "crane/load_cells"
HOIST_TOPIC = "crane/hoist_cmd"
INPUT_TOPICS = (HOIST_TOPIC, CELLS_TOPIC, ANGLE_TOPIC)


@dataclass
class ChargeRecord:
    angle_time: FloatArray
    angle: FloatArray
    cells_time: FloatArray
    main_hoist_kg: FloatArray
    aux_hoist_kg: FloatArray
    hoist_time: FloatArray
    hoist: FloatArray  # columns: main_hoist_rpm, aux_hoist_rpm, main_trolley_speed, aux_trolley_speed
    rejected: dict[str, int] = field(default_factory=dict)


def _stamp(msg: Any, log_ns: int) -> float:
    st = msg.header.stamp
    if st.sec == 0 and st.nanosec == 0:
        return log_ns * 1e-9
    return float(st.sec) + float(st.nanosec) * 1e-9


def read_charge(path: Path) -> ChargeRecord:
    """Read the input topics of a charge; non-finite values are dropped and counted.

    Out-of-order stamps are kept here (sorted later by the consumers that need
    monotonic time) but counted; the tilt cleaner rejects them for the flow model.
    """
    rejected: Counter[str] = Counter()
    angles: list[tuple[float, float]] = []
    cells: list[tuple[float, float, float]] = []
    hoist: list[tuple[float, float, float, float, float]] = []
    last: dict[str, float] = {}
    for item in read_messages(path, set(INPUT_TOPICS)):
        m = item.message
        t = _stamp(m, item.stamp_ns)
        if item.topic in last and t < last[item.topic]:
            rejected[f"{item.topic}:time_backwards"] += 1
            continue
        if item.topic == ANGLE_TOPIC:
            values: tuple[float, ...] = (m.angle,)
        elif item.topic == CELLS_TOPIC:
            values = (m.main_hoist_kg, m.aux_hoist_kg)
        else:
            values = (m.main_hoist_rpm, m.aux_hoist_rpm, m.main_trolley_speed, m.aux_trolley_speed)
        if not all(math.isfinite(v) for v in values):
            rejected[f"{item.topic}:non_finite"] += 1
            continue
        last[item.topic] = t
        if item.topic == ANGLE_TOPIC:
            angles.append((t, values[0]))
        elif item.topic == CELLS_TOPIC:
            cells.append((t, values[0], values[1]))
        else:
            hoist.append((t, *values))  # type: ignore[arg-type]
    if len(angles) < 2 and len(hoist) < 2:
        raise BagError(f"{path}: no charge in this bag (needs {ANGLE_TOPIC} or {HOIST_TOPIC})")
    a = np.array(angles, dtype=float).reshape(-1, 2)
    c = np.array(cells, dtype=float).reshape(-1, 3)
    h = np.array(hoist, dtype=float).reshape(-1, 5)
    return ChargeRecord(a[:, 0], a[:, 1], c[:, 0], c[:, 1], c[:, 2], h[:, 0], h[:, 1:], dict(rejected))
