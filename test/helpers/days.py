"""A crane's day as closed-form streams for the core's lifecycle tests: (time s, HM kg, tilt rad)
samples at DT, one stream for the load cells and the tilt alike."""

from __future__ import annotations

import math

import numpy as np

EMPTY = 138600.0  # kg, the reference plant's empty ladle
CAPACITY = 340000.0  # kg of hot metal a ladle holds
DT = 0.1  # s between samples

Day = list[tuple[float, float, float]]


def pour(t0: float, m0: float, pour_s: float = 40.0, back_to: float = 0.0) -> Day:
    """One ladle: 10 s upright and full, a pour to empty while tilting to 100 deg, the tilt back
    to ``back_to``."""
    out = []
    for t in np.arange(0.0, 10.0, DT):
        out.append((t0 + t, m0, 0.0))
    for t in np.arange(0.0, pour_s, DT):
        out.append((t0 + 10.0 + t, m0 * (1.0 - t / pour_s), math.radians(100.0) * t / pour_s))
    for t in np.arange(0.0, 10.0, DT):
        out.append((t0 + 10.0 + pour_s + t, 0.0, math.radians(100.0) + (back_to - math.radians(100.0)) * t / 10.0))
    return out


def hooks_only(t0: float, seconds: float) -> Day:
    """The hooks without a ladle: the load cells weigh the hook blocks only."""
    return [(t0 + t, -EMPTY, 0.0) for t in np.arange(0.0, seconds, DT)]
