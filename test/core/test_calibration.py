"""The angle-driven pour and the fit of c over a finished charge's samples (Tables 3-4)."""

from __future__ import annotations

import numpy as np
import pytest

from ladle_twin_ros.core.calibration import PAPER_SWEEP, angle_pour, fit_charge
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.shift import ChargeSamples

STEP = 0.01  # s, the flow's integration step


def _charge(plant: Plant, c: float) -> ChargeSamples:
    """Tilts every 2 s up to 88 deg over 300 s, load cells at 10 Hz weighing the twin's own HM at
    ``c``: a charge whose best c is ``c`` exactly."""
    tilt_time = np.arange(0.0, 300.0 + 1e-9, 2.0)
    tilt = np.radians(np.interp(tilt_time, [0.0, 10.0, 40.0, 300.0], [0.0, 0.0, 19.0, 88.0]))
    truth = angle_pour(tilt_time, tilt, tilt_time, np.zeros_like(tilt_time), plant.hm_mass, plant, c, STEP)
    cells_time = np.arange(0.0, 300.0, 0.1)
    cells_hm = np.interp(cells_time, truth.curve.time, truth.curve.hm_mass)
    return ChargeSamples(list(tilt_time), list(tilt), list(cells_time), list(cells_hm), plant.hm_mass)


def test_angle_pour_holds_the_charge_and_matches_its_own_load_cells(plant: Plant) -> None:
    s = _charge(plant, 0.3)
    res = angle_pour(np.array(s.tilt_time), np.array(s.tilt), np.array(s.cells_time), np.array(s.cells_hm),
                     s.initial_hm_mass, plant, 0.3, STEP)
    poured_plus_held = res.curve.poured_mass + res.curve.hm_mass
    assert np.allclose(poured_plus_held, plant.hm_mass, rtol=1e-9)
    assert res.error.error_percent < 1e-3
    assert res.initial_hm_mass == plant.hm_mass


def test_fit_charge_finds_the_c_that_made_the_charge(plant: Plant) -> None:
    cal = fit_charge(_charge(plant, 0.3), plant, STEP)
    assert [r.c for r in cal.sweep] == pytest.approx(list(PAPER_SWEEP))
    assert cal.best_sweep.c == pytest.approx(0.3)
    assert cal.optimum.c == pytest.approx(0.3, abs=2e-3)
    assert cal.optimum.error_percent <= cal.best_sweep.error_percent
