"""Brent's bounded scalar minimisation: the calibration's optimiser over c.

The same iteration as SciPy's ``minimize_scalar(method="bounded")`` (``scipy.optimize.fminbound``,
BSD licence; Brent, *Algorithms for Minimization without Derivatives*, 1973, ch. 5: golden-section
steps, parabolic ones where the parabola is acceptable), written with :mod:`math` so that a
calibration does not import SciPy (about 0.4 s of CPU in every process that fits a charge, the
comparator node's included). test/core/test_brent.py holds it equal to SciPy's, step for step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from ladle_twin_ros.core.validation import InputError

_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


@dataclass(frozen=True)
class BoundedMinimum:
    x: float  # the best point found
    fun: float  # f there
    evaluations: int
    converged: bool  # within ``xatol`` before ``max_evaluations``


def _sign(x: float) -> float:
    """numpy.sign's, and 1 at 0 (as fminbound's ``sign(x) + (x == 0)``)."""
    return 1.0 if x >= 0.0 else -1.0


def minimize_bounded(  # noqa: PLR0912, PLR0915 (SciPy's iteration kept whole, to read beside it)
        f: Callable[[float], float], lower: float, upper: float, xatol: float = 1e-5,
        max_evaluations: int = 500) -> BoundedMinimum:
    """A local minimum of ``f`` over [``lower``, ``upper``] to within ``xatol``."""
    if not (math.isfinite(lower) and math.isfinite(upper)) or lower > upper:
        raise InputError(f"bounds must be finite and ordered, got ({lower}, {upper})")
    a, b = lower, upper
    fulc = a + _GOLDEN * (b - a)
    nfc = xf = fulc
    rat = e = 0.0
    fx = f(xf)
    evaluations = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    converged = True
    while abs(xf - xm) > tol2 - 0.5 * (b - a):
        golden = True
        if abs(e) > tol1:  # try a parabola through the three best points
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r, e = e, rat
            if abs(p) < abs(0.5 * q * r) and q * (a - xf) < p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 * _sign(xm - xf)
            else:
                golden = True
        if golden:
            e = a - xf if xf >= xm else b - xf
            rat = _GOLDEN * e
        x = xf + _sign(rat) * max(abs(rat), tol1)
        fu = f(x)
        evaluations += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc == xf or fulc == nfc:  # noqa: PLR1714, SIM109 (floats)
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if evaluations >= max_evaluations:
            converged = False
            break
    return BoundedMinimum(xf, fx, evaluations, converged and not math.isnan(fx))
