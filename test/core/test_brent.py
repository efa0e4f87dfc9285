"""core.brent against SciPy's bounded minimize_scalar, the iteration it restates: the same points
evaluated in the same order, the same minimum, on smooth, kinked, flat and noisy functions."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from ladle_twin_ros.core.brent import minimize_bounded
from ladle_twin_ros.core.validation import InputError

_RNG = np.random.default_rng(7)
_NOISE = _RNG.normal(0.0, 0.02, 4001)

FUNCTIONS: dict[str, Callable[[float], float]] = {
    "parabola": lambda x: (x - 0.31) ** 2,
    "kinked": lambda x: abs(x - 0.4) + 0.1 * x,
    "at the bound": lambda x: x,
    "flat": lambda x: 1.0,
    "two minima": lambda x: math.sin(12.0 * x) + 0.3 * x,
    # a calibration's error: noisy, not smooth in c (samples, the 2 % start rule)
    "noisy": lambda x: 1.0 + 40.0 * (x - 0.27) ** 2 + float(_NOISE[round(x * 4000)]),
}


@pytest.mark.parametrize("name", list(FUNCTIONS))
@pytest.mark.parametrize("xatol", [1e-3, 1e-5])
def test_the_same_steps_as_scipy(name: str, xatol: float) -> None:
    f = FUNCTIONS[name]
    ours: list[float] = []
    theirs: list[float] = []

    def seen(into: list[float]) -> Callable[[float], float]:
        def g(x: float) -> float:
            into.append(float(x))
            return f(float(x))
        return g
    got = minimize_bounded(seen(ours), 0.05, 1.0, xatol=xatol)
    ref = minimize_scalar(seen(theirs), bounds=(0.05, 1.0), method="bounded", options={"xatol": xatol})
    assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-15)
    assert got.x == pytest.approx(float(ref.x), rel=1e-12) and got.fun == pytest.approx(float(ref.fun), rel=1e-12)
    assert got.evaluations == ref.nfev and got.converged == ref.success


def test_a_parabola_s_minimum_within_the_tolerance() -> None:
    got = minimize_bounded(lambda x: (x - 0.3) ** 2, 0.05, 1.0, xatol=1e-6)
    assert abs(got.x - 0.3) < 1e-6 and got.converged


def test_too_few_evaluations_is_not_converged() -> None:
    got = minimize_bounded(lambda x: (x - 0.3) ** 2, 0.05, 1.0, xatol=1e-9, max_evaluations=4)
    assert got.evaluations == 4 and not got.converged


@pytest.mark.parametrize("bounds", [(1.0, 0.05), (0.05, math.inf), (math.nan, 1.0)])
def test_bad_bounds_are_refused(bounds: tuple[float, float]) -> None:
    with pytest.raises(InputError, match="bounds"):
        minimize_bounded(lambda x: x, *bounds)
