"""The drift rule (core.drift) on campaigns generated here: a ladle whose c falls 0.015 a charge
and ladles that only scatter by +-0.005."""

from __future__ import annotations

import numpy as np
import pytest

from ladle_twin_ros.core.drift import DriftRule, judge, ladle_c


def _campaign(seed: int, fall: float, charges: int = 30, c0: float = 0.34) -> list[float]:
    rng = np.random.default_rng(seed)
    return [c0 - fall * k + float(rng.uniform(-0.005, 0.005)) for k in range(charges)]


def test_a_ladle_falling_0015_a_charge_is_flagged_within_five_charges() -> None:
    found = [judge(_campaign(seed, 0.015, charges=8)).drift_detected_at_charge for seed in range(300)]
    assert all(k is not None and k <= 5 for k in found), found


def test_a_ladle_that_only_scatters_is_never_flagged() -> None:
    for seed in range(300):
        campaign = _campaign(seed, 0.0, charges=60)
        result = judge(campaign)
        assert not result.drift and result.drift_detected_at_charge is None
        # the ladle's c at every charge: its recent mean, or a trend that scatter alone now and
        # then seems to show (0.7 % of the charges), never far off (measured at most 0.0082)
        for k in range(1, 60):
            assert judge(campaign[:k]).c_next == pytest.approx(0.34, abs=0.01)


def test_the_ladles_c_follows_a_fall_slower_than_the_drift_rule_flags() -> None:
    """0.01 a charge (the CUSUM tuned for 0.015): from its 6th charge on (5 before it), the
    ladle's c follows the fall, within 0.005 on average (the recent mean would lag it by 0.02)."""
    for seed in range(100):
        campaign = _campaign(seed, 0.01, charges=9)
        for k in range(5, 9):
            assert judge(campaign[:k]).c_next == pytest.approx(0.34 - 0.01 * k, abs=0.012)
    errors = []
    for seed in range(100):
        own = ladle_c([(float(k), c) for k, c in enumerate(_campaign(seed, 0.01, charges=9)[:6])], 5.5)
        assert own is not None
        errors.append(abs(own - (0.34 - 0.01 * 6)))
    assert sum(errors) / len(errors) < 0.005


def test_the_trend_the_latest_and_the_next_charges_c() -> None:
    falling = judge([0.34 - 0.015 * k for k in range(10)])
    assert falling.drift and falling.charges == 10 and falling.c_latest == pytest.approx(0.205)
    assert falling.c_trend_per_charge == pytest.approx(-0.015)
    assert falling.c_next == pytest.approx(0.19)  # the trend one charge on, not the recent mean
    assert judge([]).charges == 0 and judge([0.3]).c_trend_per_charge is None
    assert judge([0.3, float("nan"), 0.31]).charges == 2


def test_the_rule_follows_the_plants_scatter() -> None:
    rule = DriftRule(scatter=0.01, drift=0.03)
    assert (rule.allowance, rule.decision) == pytest.approx((0.015, 0.04))
    assert not judge([0.34 - 0.015 * k for k in range(5)], rule).drift  # slower than this plant tells apart
    with pytest.raises(ValueError, match="scatter"):
        DriftRule(scatter=0.0)


def test_the_ladles_c_takes_only_charges_that_ended_before_it_began() -> None:
    ended = [(100.0, 0.30), (300.0, 0.32), (200.0, 0.31)]  # (end, optimum c), in any order
    assert ladle_c(ended, 50.0) is None
    assert ladle_c(ended, 250.0) == pytest.approx(0.305)
    assert ladle_c(ended, 300.0) == pytest.approx(0.31)
