"""Angle-driven pour pipeline: sample cleaning, convergence, c dependence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.ladle_geometry import LadleTables
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve, clean_angle_samples, simulate_angle_pour


def _trajectory() -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, 602.0, 2.0)  # every 2 s, as read from video
    return t, np.radians(np.interp(t, [0, 60, 500, 600], [0, 25, 85, 95]))


def _pour(tables: LadleTables, plant: Plant, c: float, dt: float = 0.01) -> PourCurve:
    t, th = _trajectory()
    samples = clean_angle_samples(t, th, plant.crane.min_tilt, plant.crane.max_tilt)
    return simulate_angle_pour(tables, samples, c, plant.hm_mass, plant.hm_density,
                               plant.ladle.lip_radius, plant.gravity, dt=dt)


def test_pour_mass_curve(tables: LadleTables, plant: Plant) -> None:
    curve = _pour(tables, plant, 0.32)
    assert curve.hm_mass[0] == plant.hm_mass
    assert np.all(np.diff(curve.hm_mass) <= 0)
    np.testing.assert_allclose(curve.hm_mass + curve.poured_mass, plant.hm_mass, rtol=1e-12)
    # tilted on past the empty angle (84.7 deg) for 100 s: what is left drains, to a few grams
    assert curve.hm_mass[-1] == pytest.approx(0.0, abs=1e-3)
    # kg/s: a plausible charging rate throughout, the last tonnes too: where A_surf -> 0 the
    # head is bounded by the depth of the liquid held (flow.head)
    assert curve.mass_flow_rate.max() < 3000.0
    assert np.all(curve.mass_flow_rate >= 0)


def test_step_halving_converges(tables: LadleTables, plant: Plant) -> None:
    coarse = _pour(tables, plant, 0.32, dt=0.02)
    fine = _pour(tables, plant, 0.32, dt=0.01)
    on_coarse = np.interp(coarse.time, fine.time, fine.poured_mass)
    assert np.max(np.abs(coarse.poured_mass - on_coarse)) < 1e-3 * plant.hm_mass


def test_lower_c_pours_slower(tables: LadleTables, plant: Plant) -> None:
    fast, slow = _pour(tables, plant, 0.6), _pour(tables, plant, 0.2)
    mid = len(fast.time) // 3
    assert fast.poured_mass[mid] > slow.poured_mass[mid]
    with pytest.raises(ValueError, match="flow resistance coefficient"):
        _pour(tables, plant, 0.0)


def test_bad_samples_are_counted_not_used(plant: Plant) -> None:
    t = [0.0, 2.0, math.nan, 4.0, 3.0, 6.0, 8.0, 10.0, 12.0]
    th = [0.0, 0.1, 0.2, 0.25, 0.3, math.inf, math.radians(170), 0.5, 0.6]
    s = clean_angle_samples(t, th, plant.crane.min_tilt, plant.crane.max_tilt)
    assert s.time.tolist() == [0.0, 2.0, 4.0, 10.0, 12.0]
    assert s.tilt.tolist() == [0.0, 0.1, 0.25, 0.5, 0.6]
    assert s.rejected == {"non_finite_time": 1, "non_finite_tilt": 1,
                          "time_not_increasing": 1, "tilt_out_of_range": 1}
    assert s.rejected_total == 4
    with pytest.raises(ValueError, match="fewer than 2"):
        clean_angle_samples([0.0, math.nan], [0.0, 0.1], -1.0, 2.0)
    with pytest.raises(ValueError, match="equal length"):
        clean_angle_samples([0.0, 1.0], [0.0], -1.0, 2.0)
