"""Weight comparison (Sect. 4.3, Table 3 definition) and c calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.calibration import PAPER_SWEEP, calibrate_charge, mean_c
from ladle_twin_ros.core.comparison import (
    ChargeError,
    WeightComparator,
    compare_curves,
    error_percent,
    measured_hm_mass,
)
from ladle_twin_ros.core.plant import Plant


def test_measured_hm_subtracts_tare(plant: Plant) -> None:
    tare = plant.ladle.empty_mass + plant.crane.main_hook_mass + plant.crane.aux_hook_mass
    assert measured_hm_mass(tare + 300000.0, 0.0, plant) == pytest.approx(300000.0)
    assert measured_hm_mass(tare, 1000.0, plant) == pytest.approx(1000.0)
    with pytest.raises(ValueError, match="aux_hoist_kg"):
        measured_hm_mass(1.0, math.nan, plant)


def test_error_includes_empty_ladle() -> None:
    # |300 - 290| t / (300 + 138.6) t
    assert error_percent(300e3, 290e3, 138.6e3) == pytest.approx(10 / 438.6 * 100)


def test_comparator_windows() -> None:
    comp = WeightComparator(100e3, 100e3)
    s = comp.update(100e3, 90e3)  # not pouring yet: not in the means
    assert not s.pouring_started and math.isnan(s.mean_error_percent)
    s = comp.update(97e3, 97e3)
    assert s.pouring_started and s.mean_error_percent == 0.0 and s.in_first75
    s = comp.update(50e3, 40e3)
    assert s.mean_error_percent == pytest.approx((0 + 10 / 150 * 100) / 2)
    s = comp.update(20e3, 20e3)  # 25 % remain: first-75 window closed
    assert not s.in_first75 and s.sample_count == 3
    assert s.mean_error_percent_first75 == pytest.approx(10 / 150 * 100 / 2)


def test_compare_curves_and_no_pour() -> None:
    t = np.linspace(0, 100, 101)
    meas = np.where(t < 20, 300e3, np.maximum(300e3 - 3e3 * (t - 20), 0.0))
    same = compare_curves(t, meas, t, meas, 300e3, 138.6e3, 0.3)
    assert same.error_percent == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="never falls"):
        compare_curves(t, np.full_like(t, 300e3), t, meas, 300e3, 138.6e3, 0.3)


def test_calibration_finds_the_minimum() -> None:
    def evaluate(c: float) -> ChargeError:
        return ChargeError(c, 1.0 + 40 * (c - 0.37) ** 2, 0.5, 10)

    cal = calibrate_charge(evaluate)
    assert [e.c for e in cal.sweep] == list(PAPER_SWEEP)
    assert PAPER_SWEEP == (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2)
    assert cal.best_sweep.c == 0.4
    assert cal.optimum.c == pytest.approx(0.37, abs=2e-3)
    other = calibrate_charge(lambda c: ChargeError(c, 1.0 + 40 * (c - 0.25) ** 2, 0.5, 10))
    assert other.best_sweep.c in (0.2, 0.3)
    # the mean of the optima, not of the 0.1-grid values
    assert mean_c([cal, other]) == pytest.approx((0.37 + 0.25) / 2, abs=2e-3)
    with pytest.raises(ValueError, match="at least one"):
        mean_c([])


def test_a_wall_clock_stamped_charge_is_compared_as_one_stamped_from_zero() -> None:
    """Stamps of the plant's clock (~1.8e9 s) resolve 0.24 us: the curve's ends take the
    measurements stamped within a stamp's tolerance, not seconds of them (the lift onto the hooks
    before the curve would count as a pour)."""
    m0, empty = 330e3, 138.6e3
    sim_t = np.arange(0.0, 100.0 + 1e-9, 0.01)
    sim = m0 * (1.0 - 0.5 * sim_t / 100.0)
    meas_t = np.round(np.arange(-1.5, 101.5, 0.1), 6)
    meas = np.where(meas_t < 0.0, 0.2 * m0, np.interp(meas_t, sim_t, sim) * 1.01)
    at_zero = compare_curves(meas_t, meas, sim_t, sim, m0, empty, 0.3)
    for offset in (1.8e9, 4.1e9):
        shifted = compare_curves(meas_t + offset, meas, sim_t + offset, sim, m0, empty, 0.3)
        assert shifted.samples == at_zero.samples
        assert shifted.error_percent == pytest.approx(at_zero.error_percent, rel=1e-6)
