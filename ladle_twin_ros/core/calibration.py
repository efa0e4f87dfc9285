"""Fit the flow resistance coefficient c per charge and over a set of charges (Tables 3-4)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.brent import minimize_bounded
from ladle_twin_ros.core.comparison import ChargeError, compare_curves
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import PourCurve, angle_grid, clean_angle_samples, pour_along
from ladle_twin_ros.core.shift import ChargeSamples
from ladle_twin_ros.core.validation import InputError

PAPER_SWEEP = tuple(round(1.0 - 0.1 * k, 1) for k in range(9))  # 1.0 ... 0.2


@dataclass(frozen=True)
class OfflineResult:
    """The twin's pour of one charge and its error against the load cells."""

    curve: PourCurve
    error: ChargeError
    initial_hm_mass: float


class AnglePour:
    """One charge's angle-driven pour (the paper's Sect. 4.3 validation: the flow, Eq. 11-15,
    driven by the tilt samples from ``initial_hm_mass`` kg, compared with the load cells' HM, kg)
    at any c: the tilt cleaned and the ladle along the grid computed once for the some 25 c of a
    calibration."""

    def __init__(self, angle_time: NDArray[np.float64], angle: NDArray[np.float64],
                 cells_time: NDArray[np.float64], cells_hm: NDArray[np.float64], initial_hm_mass: float,
                 plant: Plant, integration_step: float) -> None:
        self.plant = plant
        self.tables = tables_for(plant)
        samples = clean_angle_samples(angle_time, angle, plant.crane.min_tilt, plant.crane.max_tilt)
        self.grid = angle_grid(self.tables, samples, integration_step)
        self.cells_time, self.cells_hm = cells_time, cells_hm
        self.initial_hm_mass = initial_hm_mass

    def at(self, c: float) -> OfflineResult:
        """The pour at ``c`` and its error."""
        plant, m0 = self.plant, self.initial_hm_mass
        curve = pour_along(self.tables, self.grid, c, m0, plant.hm_density, plant.ladle.lip_radius,
                           plant.gravity)
        error = compare_curves(self.cells_time, self.cells_hm, curve.time, curve.hm_mass, m0,
                               plant.ladle.empty_mass, c)
        return OfflineResult(curve, error, m0)

    def error(self, c: float) -> ChargeError:
        return self.at(c).error


def angle_pour(angle_time: NDArray[np.float64], angle: NDArray[np.float64], cells_time: NDArray[np.float64],
               cells_hm: NDArray[np.float64], initial_hm_mass: float, plant: Plant, c: float,
               integration_step: float) -> OfflineResult:
    """:class:`AnglePour` at one ``c``."""
    return AnglePour(angle_time, angle, cells_time, cells_hm, initial_hm_mass, plant, integration_step).at(c)


@dataclass(frozen=True)
class ChargeCalibration:
    sweep: tuple[ChargeError, ...]  # one per c of the sweep
    best_sweep: ChargeError  # Table 3: the sweep's best c
    optimum: ChargeError  # continuous optimum of the mean error over the pour


def calibrate_charge(
    evaluate: Callable[[float], ChargeError],
    sweep: Sequence[float] = PAPER_SWEEP,
    bounds: tuple[float, float] = (0.05, 1.0),
) -> ChargeCalibration:
    """Run the sweep, then a bounded scalar optimiser around the whole range.

    The error is not smooth in c (samples, the 2 % start rule), so the optimiser
    is Brent's bounded method started over the full bounds and its result is
    kept only if it beats the sweep's best.
    """
    results = tuple(evaluate(c) for c in sweep)
    best = min(results, key=lambda r: r.error_percent)
    res = minimize_bounded(lambda c: evaluate(c).error_percent, *bounds, xatol=1e-3)
    opt = evaluate(res.x)
    return ChargeCalibration(results, best, opt if opt.error_percent <= best.error_percent else best)


def mean_c(calibrations: Sequence[ChargeCalibration]) -> float:
    """The set's c: the mean of the per-charge continuous optima. (The paper's Table 3 averages
    its 0.1-grid best values; the optima carry the same information without the grid's
    rounding, e.g. 0.302/0.399/0.250 average to 0.317 where the grid values 0.3/0.4/0.3 give
    0.333.)"""
    if not calibrations:
        raise InputError("calibrations: need at least one charge")
    return float(np.mean([cal.optimum.c for cal in calibrations]))


def fit_charge(samples: ChargeSamples, plant: Plant, integration_step: float) -> ChargeCalibration:
    """:func:`calibrate_charge` of the angle-driven pour over a finished charge's samples (as the
    comparator keeps them), integrated at ``integration_step`` s."""
    pour = AnglePour(np.array(samples.tilt_time), np.array(samples.tilt), np.array(samples.cells_time),
                     np.array(samples.cells_hm), samples.initial_hm_mass, plant, integration_step)
    return calibrate_charge(pour.error)
