"""Tilt <-> aux hoist command (vertical ropes), the paper's angle -> rpm construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.kinematics import aux_pin_offset, commands_from_tilt, tilt_from_aux_height
from ladle_twin_ros.core.plant import Plant


def test_pin_height_inverse(plant: Plant) -> None:
    tilt = np.radians(np.linspace(-5, 100, 50))
    _, z = aux_pin_offset(tilt, plant)
    np.testing.assert_allclose(tilt_from_aux_height(z, plant), tilt, atol=1e-9)


def test_held_commands_reproduce_the_tilt(plant: Plant) -> None:
    t = np.arange(0.0, 300.0, 2.0)
    tilt = np.radians(np.interp(t, [0, 10, 40, 298], [0, 0, 19, 88]))
    cmd = commands_from_tilt(t, tilt, plant)
    assert cmd.clamped == 0
    # integrate the held rope speed from the first pin height
    rope = np.array([plant.crane.rope_speed(r) for r in cmd.aux_hoist_rpm])
    _, z0 = aux_pin_offset(tilt[0], plant)
    z = float(z0) + np.concatenate([[0.0], np.cumsum(rope[:-1] * np.diff(t))])
    np.testing.assert_allclose(tilt_from_aux_height(z, plant), tilt, atol=1e-9)
    assert np.all(cmd.main_hoist_rpm == 0)


def test_limits_and_bad_input(plant: Plant) -> None:
    t = np.array([0.0, 0.1, 0.2])
    tilt = np.radians([0.0, 30.0, 30.0])  # 30 deg in 0.1 s is beyond the drive
    cmd = commands_from_tilt(t, tilt, plant)
    assert cmd.clamped >= 1
    assert np.max(np.abs(cmd.aux_hoist_rpm)) == pytest.approx(plant.crane.max_hoist_rpm)
    with pytest.raises(ValueError, match="increasing"):
        commands_from_tilt(np.array([0.0, 0.0]), np.array([0.0, 0.1]), plant)
    with pytest.raises(ValueError, match="finite"):
        commands_from_tilt(np.array([0.0, 1.0]), np.array([0.0, math.nan]), plant)
