"""Fit the flow resistance coefficient c per charge and over a set of charges (Tables 3-4)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ladle_twin_ros.core.comparison import ChargeError
from ladle_twin_ros.core.validation import InputError

PAPER_SWEEP = tuple(round(1.0 - 0.1 * k, 1) for k in range(9))  # 1.0 ... 0.2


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
    from scipy.optimize import minimize_scalar  # noqa: PLC0415 - 0.4 s to import; only calibration needs it

    res = minimize_scalar(lambda c: evaluate(float(c)).error_percent, bounds=bounds,
                          method="bounded", options={"xatol": 1e-3})
    opt = evaluate(float(res.x))
    return ChargeCalibration(results, best, opt if opt.error_percent <= best.error_percent else best)


def mean_c(calibrations: Sequence[ChargeCalibration]) -> float:
    """The set's c: the mean of the per-charge continuous optima. (The paper's Table 3 averages
    its 0.1-grid best values; the optima carry the same information without the grid's
    rounding, e.g. 0.302/0.399/0.250 average to 0.317 where the grid values 0.3/0.4/0.3 give
    0.333.)"""
    if not calibrations:
        raise InputError("calibrations: need at least one charge")
    return float(np.mean([cal.optimum.c for cal in calibrations]))
