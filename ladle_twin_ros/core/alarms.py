"""Alarm flags for the plant HMI: limits from the site's config, raised only after a value has
stayed beyond its limit for a hold time (of the values' own time stamps), so a single stray value
does not trip them and a flag does not chatter around its limit."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ladle_twin_ros.core.validation import InputError


@dataclass(frozen=True)
class AlarmLimits:
    max_pour_rate: float  # kg/s, the site's allowed hot-metal pouring rate
    max_weight_error_percent: float  # %, twin vs load cells (comparator, per sample)
    hold_time: float  # s a value must stay beyond its limit before the flag is raised
    stale_after: float  # s of wall time without twin outputs before "inputs stale"

    def __post_init__(self) -> None:
        for name in ("max_pour_rate", "max_weight_error_percent", "stale_after"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"alarm limit {name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.hold_time) and self.hold_time >= 0.0):
            raise InputError(f"alarm hold_time must be >= 0 s, got {self.hold_time!r}")


class HeldLimit:
    """A flag raised once ``value > limit`` has held for ``hold_time`` s, cleared as soon as
    the value is back within the limit. Samples whose time goes backwards are ignored."""

    def __init__(self, limit: float, hold_time: float) -> None:
        self.limit = limit
        self.hold_time = hold_time
        self.active = False
        self._beyond_since: float | None = None
        self._last_time = -math.inf

    def update(self, t: float, value: float) -> bool:
        if t < self._last_time or not math.isfinite(value):
            return self.active
        self._last_time = t
        if value > self.limit:
            if self._beyond_since is None:
                self._beyond_since = t
            self.active = t - self._beyond_since >= self.hold_time
        else:
            self._beyond_since = None
            self.active = False
        return self.active
