"""Angle-driven pour: a measured tilt trajectory theta(t) and c -> HM mass and flow curves.

This is how the paper validated the twin (Sect. 4.3): ladle angles read from
video every 2 s, interpolated, drive the flow model (Eq. 11-15), and the HM
mass curve is compared with the load cells.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.ladle_geometry import LadleTables
from ladle_twin_ros.core.pour_kernel import integrate_volume
from ladle_twin_ros.core.validation import InputError, flow_coefficient, non_negative, positive

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AngleSamples:
    """Tilt samples that passed the checks, and how many were dropped per reason."""

    time: FloatArray  # s, strictly increasing
    tilt: FloatArray  # rad
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


def clean_angle_samples(
    times: FloatArray | list[float],
    tilts: FloatArray | list[float],
    tilt_min: float,
    tilt_max: float,
) -> AngleSamples:
    """Drop bad samples and count them: non-finite time or tilt, time not after the
    last kept sample (backwards or repeated), tilt outside [tilt_min, tilt_max].

    Raises ValueError when the inputs differ in length or fewer than 2 samples remain.
    """
    t = np.asarray(times, dtype=float)
    th = np.asarray(tilts, dtype=float)
    if t.shape != th.shape or t.ndim != 1:
        raise InputError(f"times and tilts must be 1-D of equal length, got {t.shape} and {th.shape}")
    rejected: Counter[str] = Counter()
    keep_t: list[float] = []
    keep_th: list[float] = []
    for ti, thi in zip(t.tolist(), th.tolist(), strict=True):
        if not math.isfinite(ti):
            rejected["non_finite_time"] += 1
        elif not math.isfinite(thi):
            rejected["non_finite_tilt"] += 1
        elif keep_t and ti <= keep_t[-1]:
            rejected["time_not_increasing"] += 1
        elif not tilt_min <= thi <= tilt_max:
            rejected["tilt_out_of_range"] += 1
        else:
            keep_t.append(ti)
            keep_th.append(thi)
    if len(keep_t) < 2:
        raise InputError(
            f"tilts: fewer than 2 usable samples ({len(keep_t)} of {t.size}; rejected {dict(rejected)})"
        )
    return AngleSamples(np.array(keep_t), np.array(keep_th), dict(rejected))


@dataclass(frozen=True)
class PourCurve:
    time: FloatArray  # s
    tilt: FloatArray  # rad
    hm_mass: FloatArray  # kg held in the ladle
    poured_mass: FloatArray  # kg
    mass_flow_rate: FloatArray  # kg/s, mean over each step (0 at the first sample)
    c: float
    rejected: dict[str, int]


@dataclass(frozen=True)
class AngleGrid:
    """The integration grid of an angle-driven pour and the ladle along it: what does not depend
    on c, computed once for the many c of a calibration."""

    time: FloatArray  # s, from the first to the last sample at step dt
    tilt: FloatArray  # rad, interpolated linearly between the samples
    at: FloatArray  # the ladle at each grid point (LadleTables.section_array)
    mid: FloatArray  # ... at each step's middle tilt
    rejected: dict[str, int]  # the samples' (AngleSamples.rejected)


def angle_grid(tables: LadleTables, samples: AngleSamples, dt: float = 0.01) -> AngleGrid:
    """The grid from the first to the last sample at step ``dt``, the tilt between samples
    linear, as the paper interpolated its 2 s video angles."""
    positive("dt", dt)
    t0, t1 = float(samples.time[0]), float(samples.time[-1])
    n = max(1, math.ceil((t1 - t0) / dt - 1e-9))
    grid = np.minimum(t0 + dt * np.arange(n + 1), t1)
    tilt = np.interp(grid, samples.time, samples.tilt)
    if tilt.min() < tables.theta_min or tilt.max() > tables.theta_max:
        raise InputError("tilts: samples outside the ladle tables' range")
    mid = tables.section_array(0.5 * (tilt[:-1] + tilt[1:]))
    return AngleGrid(grid, tilt, tables.section_array(tilt), mid, dict(samples.rejected))


def simulate_angle_pour(
    tables: LadleTables,
    samples: AngleSamples,
    c: float,
    initial_hm_mass: float,
    density: float,
    lip_radius: float,
    gravity: float,
    dt: float = 0.01,
    c_schedule: tuple[FloatArray, FloatArray] | None = None,
) -> PourCurve:
    """Integrate Eq. 12 along the interpolated tilt at step ``dt`` (midpoint rule): :func:`pour_along`
    :func:`angle_grid`."""
    return pour_along(tables, angle_grid(tables, samples, dt), c, initial_hm_mass, density, lip_radius,
                      gravity, c_schedule)


def pour_along(
    tables: LadleTables,
    grid: AngleGrid,
    c: float,
    initial_hm_mass: float,
    density: float,
    lip_radius: float,
    gravity: float,
    c_schedule: tuple[FloatArray, FloatArray] | None = None,
) -> PourCurve:
    """Integrate Eq. 12 along ``grid`` (midpoint rule, :func:`~ladle_twin_ros.core.flow.pour_step`'s
    steps, compiled: core.pour_kernel). ``c_schedule``: c changing in time, (stamps, c),
    interpolated linearly (a pour whose lip fouls; a twin following an online estimate); the
    curve's ``c`` stays ``c``."""
    c = flow_coefficient("c", c)
    if c_schedule is not None:
        for value in np.asarray(c_schedule[1], dtype=float).tolist():
            flow_coefficient("c_schedule", value)
    positive("density", density)
    m0 = non_negative("initial_hm_mass", initial_hm_mass)
    v0 = m0 / density
    if v0 > float(tables.capacity.max()) * (1 + 1e-9):
        raise InputError(f"initial_hm_mass={m0:.0f} kg does not fit in the ladle")
    time = grid.time
    steps = np.diff(time)
    c_at = (np.full(steps.size, c) if c_schedule is None else
            np.interp(0.5 * (time[:-1] + time[1:]), c_schedule[0], c_schedule[1]))
    volume = integrate_volume(tables, v0, steps, grid.at, grid.mid, c_at, lip_radius, gravity)
    hm = volume * density
    poured = m0 - hm
    rate = np.zeros(time.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate[1:] = np.where(steps > 0, -np.diff(hm) / steps, 0.0)
    return PourCurve(time, grid.tilt, hm, poured, rate, c, dict(grid.rejected))
