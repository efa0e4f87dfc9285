"""Input checks shared by the core: every public function names the bad parameter."""

from __future__ import annotations

import math


def finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value: float) -> float:
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: float) -> float:
    v = finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def in_range(name: str, value: float, low: float, high: float) -> float:
    v = finite(name, value)
    if not low <= v <= high:
        raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {value!r}")
    return v


def flow_coefficient(name: str, value: float) -> float:
    """The flow resistance coefficient c lies in (0, 1] (paper Sect. 4)."""
    v = finite(name, value)
    if not 0.0 < v <= 1.0:
        raise ValueError(f"{name} (flow resistance coefficient c) must be in (0, 1], got {value!r}")
    return v
