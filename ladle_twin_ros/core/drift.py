"""Is a ladle's lip building up? Its optimum c, charge after charge, judged for a falling trend.

A ladle's c scatters from charge to charge (the fit of one pour, the weighing: about +-0.005 on
the sample charges); a lip building up with skull makes it fall steadily, ~0.01-0.02 a charge
before the ladle needs cleaning. The rule is a one-sided CUSUM on the charge-to-charge change of
the optimum c (Page 1954): ``S_k = max(0, S_{k-1} - (c_k - c_{k-1}) - K)``, flagged at the first
``S_k > H``, with ``K = drift / 2`` (half the fall to detect, per charge) and ``H =
DECISION_SCATTERS * scatter``. The sum of changes telescopes: ``S`` is the fall since the last
time it was at 0, less ``K`` per charge, so scatter alone (changes about 0 on average, their
spread ``sqrt(2) * scatter``) stays near 0, and a steady fall of ``drift`` adds ``drift / 2``
each charge. With the defaults (scatter 0.005, drift 0.015: ``K`` 0.0075, ``H`` 0.02) a ladle
falling 0.015 a charge is flagged by its fifth charge (S = 0.03 after four changes; 0.0225,
already past H, after three), and changes of +-0.01 (scatter +-0.005) never reach H.

The trend is the least-squares slope of c over the ladle's charges; the ladle's c for its next
charge (:func:`ladle_c`: from the charges that ended before the next began) follows the trend of
its last ``RECENT`` charges one charge on once drift is flagged, or once they fall clearly
(the slope ``TREND_T`` standard errors below 0: a fall slower than the drift the CUSUM is tuned
for), so that a drifting ladle's c does not lag it; it is their mean otherwise. Only a fall is
followed: a cleaned ladle's c jumps back up at once, it does not climb.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ladle_twin_ros.core.validation import positive

SCATTER = 0.005  # charge-to-charge scatter of a ladle's optimum c (no drift)
DRIFT = 0.015  # fall of c per charge to detect
DECISION_SCATTERS = 4.0  # H in scatters
RECENT = 5  # charges the ladle's own c is taken from
# a fall over the recent charges this many standard errors of its slope is a trend to follow,
# flagged or not (a fall slower than the drift the CUSUM is tuned for still makes the mean lag)
TREND_T = 5.0
TREND_CHARGES = 4  # at least, for that (the slope's error from 2 residual degrees of freedom)


@dataclass(frozen=True)
class DriftRule:
    scatter: float = SCATTER
    drift: float = DRIFT

    def __post_init__(self) -> None:
        positive("scatter", self.scatter)
        positive("drift", self.drift)

    @property
    def allowance(self) -> float:
        """K: the fall per charge the CUSUM lets pass."""
        return self.drift / 2.0

    @property
    def decision(self) -> float:
        """H: the accumulated fall beyond the allowance that flags drift."""
        return DECISION_SCATTERS * self.scatter


@dataclass(frozen=True)
class LadleDrift:
    charges: int
    c_latest: float | None
    c_trend_per_charge: float | None  # least-squares slope of c over the charges (None: fewer than 2)
    drift: bool
    drift_detected_at_charge: int | None  # 1-based, among the ladle's charges
    c_next: float | None  # the ladle's c for its next charge


def judge(optimum_c: Sequence[float], rule: DriftRule = DriftRule()) -> LadleDrift:
    """A ladle's optimum c over its charges, in order (complete charges only: a part of a pour fits
    a c of its own)."""
    c = [float(v) for v in optimum_c if math.isfinite(v)]
    if not c:
        return LadleDrift(0, None, None, False, None, None)
    cusum, detected = 0.0, None
    for k in range(1, len(c)):
        cusum = max(0.0, cusum - (c[k] - c[k - 1]) - rule.allowance)
        if detected is None and cusum > rule.decision:
            detected = k + 1
    slope = _slope(c)
    recent = c[-RECENT:]
    fit = _slope(recent) if len(recent) >= 3 else None  # a trend from 3 charges on: 2 say nothing of the next
    mean = sum(recent) / len(recent)
    if fit is not None and fit < 0.0 and (detected is not None or _falls_clearly(recent, fit)):
        c_next = mean + fit * (len(recent) - (len(recent) - 1) / 2.0)  # the fit, one charge on
    else:
        c_next = mean
    return LadleDrift(len(c), c[-1], slope, detected is not None, detected, c_next)


def _falls_clearly(values: Sequence[float], slope: float) -> bool:
    """The least-squares ``slope`` of ``values`` (>= TREND_CHARGES) is at least TREND_T of its
    standard errors."""
    n = len(values)
    if n < TREND_CHARGES:
        return False
    mean_k, mean_v = (n - 1) / 2.0, sum(values) / n
    residual = sum((v - mean_v - slope * (k - mean_k)) ** 2 for k, v in enumerate(values)) / (n - 2)
    spread = sum((k - mean_k) ** 2 for k in range(n))
    return -slope >= TREND_T * math.sqrt(residual / spread)


def ladle_c(charges: Sequence[tuple[float, float]], start: float,
            rule: DriftRule = DriftRule()) -> float | None:
    """The ladle's own c for its charge that starts at ``start`` (s): :func:`judge`'s ``c_next``
    over its complete charges, as (end stamp s, optimum c), that ended at or before it, in the
    order they ended (its recent mean, or its trend once drift is flagged). None: it has none."""
    earlier = [c for end, c in sorted(charges) if end <= start]
    return judge(earlier, rule).c_next


def _slope(values: Sequence[float]) -> float | None:
    n = len(values)
    if n < 2:
        return None
    mean_k, mean_v = (n - 1) / 2.0, sum(values) / n
    num = sum((k - mean_k) * (v - mean_v) for k, v in enumerate(values))
    den = sum((k - mean_k) ** 2 for k in range(n))
    return num / den
