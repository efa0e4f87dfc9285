"""Held alarm limits: a spike does not trip them, a sustained excess does, and they clear."""

from __future__ import annotations

import math

import pytest

from ladle_twin_ros.core.alarms import AlarmLimits, HeldLimit


def test_flag_needs_the_hold_time_and_clears_at_once() -> None:
    alarm = HeldLimit(limit=5000.0, hold_time=1.0)
    # a brief spike of 0.3 s (the flow's last 0.4 t past 84 deg) does not trip it
    assert not any(alarm.update(t, 9000.0) for t in (10.0, 10.1, 10.2, 10.3))
    assert not alarm.update(10.4, 100.0)
    # sustained: raised exactly once 1 s has passed beyond the limit
    assert not alarm.update(20.0, 6000.0)
    assert not alarm.update(20.99, 6000.0)
    assert alarm.update(21.0, 6000.0)
    assert not alarm.update(21.1, 4999.0)


def test_bad_samples_do_not_move_the_flag() -> None:
    alarm = HeldLimit(limit=1.0, hold_time=0.0)
    assert alarm.update(1.0, 2.0)
    assert alarm.update(0.5, 0.0)  # time going backwards: ignored
    assert alarm.update(2.0, math.nan)  # NaN: ignored
    assert not alarm.update(3.0, 0.5)


def test_limits_are_checked() -> None:
    AlarmLimits(5000.0, 5.0, 1.0, 5.0)
    with pytest.raises(ValueError, match="max_pour_rate"):
        AlarmLimits(0.0, 5.0, 1.0, 5.0)
    with pytest.raises(ValueError, match="hold_time"):
        AlarmLimits(5000.0, 5.0, -1.0, 5.0)
    with pytest.raises(ValueError, match="max_weight_error_percent"):
        AlarmLimits(5000.0, math.inf, 1.0, 5.0)
