"""Crane kinematics of the tilt with vertical ropes (the paper's angle -> aux hoist rpm).

With the main hook still and the aux trolley keeping the aux rope vertical
above the pin, the aux pin's height relative to the trunnion is
Z = -L cos(beta + theta), so theta = acos(-Z / L) - beta, and its horizontal
offset X = -L sin(beta + theta). The paper built its aux hoist rpm signal from
video angles this way (Sect. 4.3); :func:`commands_from_tilt` does the same.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError

FloatArray = NDArray[np.float64]


def tilt_angle(joint_positions: Mapping[str, float], plant: Plant) -> float:
    """The paper's "Angle Actual" (rad): the ladle's rotation on the trunnion (joint 2) plus
    the main hook's swing (joint 1), from joint positions by name; KeyError names a missing one."""
    return float(joint_positions[plant.joints[0].name] + joint_positions[plant.joints[1].name])


def aux_pin_offset(tilt: FloatArray | float, plant: Plant) -> tuple[FloatArray, FloatArray]:
    """(X, Z) of the aux pin relative to the trunnion axis, m, at ``tilt`` (rad)."""
    lad = plant.ladle
    angle = np.asarray(tilt, dtype=float) + lad.aux_pin_angle
    return -lad.aux_pin_distance * np.sin(angle), -lad.aux_pin_distance * np.cos(angle)


def tilt_from_aux_height(z: FloatArray | float, plant: Plant) -> FloatArray:
    """Inverse of the pin height: theta = acos(-Z / L) - beta."""
    lad = plant.ladle
    ratio = np.clip(-np.asarray(z, dtype=float) / lad.aux_pin_distance, -1.0, 1.0)
    return np.arccos(ratio) - lad.aux_pin_angle


@dataclass(frozen=True)
class CommandSeries:
    time: FloatArray
    main_hoist_rpm: FloatArray
    aux_hoist_rpm: FloatArray
    main_trolley_speed: FloatArray
    aux_trolley_speed: FloatArray
    clamped: int  # samples limited to the drive's max rpm / trolley speed


def commands_from_tilt(time: FloatArray, tilt: FloatArray, plant: Plant) -> CommandSeries:
    """Hoist and trolley commands that follow ``tilt(time)``, held between samples.

    The command at ``time[k]`` drives the crane until ``time[k+1]``: its rates are
    the pin's motion over that interval, so integrating the held commands
    reproduces the tilt at every sample (unless a limit clamps them).
    """
    t = np.asarray(time, dtype=float)
    th = np.asarray(tilt, dtype=float)
    if t.ndim != 1 or t.shape != th.shape or t.size < 2:
        raise InputError("time and tilt must be 1-D, equal length, at least 2 samples")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(th)):
        raise InputError("time and tilt must be finite")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("time must be strictly increasing")
    x, z = aux_pin_offset(th, plant)
    crane = plant.crane
    rope_speed = np.append(np.diff(z) / dt, 0.0)
    trolley = np.append(np.diff(x) / dt, 0.0)
    rpm = crane.drum_rpm(1.0) * rope_speed
    clamped = int(np.count_nonzero(np.abs(rpm) > crane.max_hoist_rpm)
                  + np.count_nonzero(np.abs(trolley) > crane.max_trolley_speed))
    rpm = np.clip(rpm, -crane.max_hoist_rpm, crane.max_hoist_rpm)
    trolley = np.clip(trolley, -crane.max_trolley_speed, crane.max_trolley_speed)
    zeros = np.zeros_like(t)
    return CommandSeries(t, zeros, rpm, zeros.copy(), trolley, clamped)


def aux_command_for_step(now: float, start: float, goal: float, dt: float,
                         plant: Plant) -> tuple[float, float]:
    """(aux hoist rpm, aux trolley m/s) that take the tilt from ``start`` to ``goal`` over
    ``[now, now + dt]`` (:func:`commands_from_tilt` over one step); the main hoist and trolley
    stay still. A pour controller's command for its next tick."""
    commands = commands_from_tilt(np.array([now, now + dt]), np.array([start, goal]), plant)
    return float(commands.aux_hoist_rpm[0]), float(commands.aux_trolley_speed[0])
