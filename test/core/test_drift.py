"""The drift rule (core.drift) on campaigns generated here: a ladle whose c falls 0.015 a charge
and ladles that only scatter by +-0.005."""

from __future__ import annotations

import numpy as np
import pytest

from ladle_twin_ros.core.drift import DriftRule, judge


def _campaign(seed: int, fall: float, charges: int = 30, c0: float = 0.34) -> list[float]:
    rng = np.random.default_rng(seed)
    return [c0 - fall * k + float(rng.uniform(-0.005, 0.005)) for k in range(charges)]


def test_a_ladle_falling_0015_a_charge_is_flagged_within_five_charges() -> None:
    found = [judge(_campaign(seed, 0.015, charges=8)).drift_detected_at_charge for seed in range(300)]
    assert all(k is not None and k <= 5 for k in found), found


def test_a_ladle_that_only_scatters_is_never_flagged() -> None:
    for seed in range(300):
        result = judge(_campaign(seed, 0.0, charges=60))
        assert not result.drift and result.drift_detected_at_charge is None
        assert result.c_next == pytest.approx(0.34, abs=0.005)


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
