"""The pour planner (the flow model inverted): plan -> the forward model gives the target back;
the limits hold; what cannot be met is said, not clipped silently."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import AngleSamples, simulate_angle_pour
from ladle_twin_ros.core.pour_plan import (
    FlowTarget,
    max_tilt_rate,
    plan_pour,
    rms_rate_error_percent,
    tip_out_limit,
)
from ladle_twin_ros.core.validation import InputError

CHARGE = 331500.0


def _forward(plant: Plant, plan_time: np.ndarray, tilt: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray,
                                                                                       np.ndarray]:
    """The plan's tilt through the angle-driven pour at 10 ms (as the twin's flow integrates it)."""
    curve = simulate_angle_pour(tables_for(plant), AngleSamples(plan_time, tilt), c, CHARGE, plant.hm_density,
                                plant.ladle.lip_radius, plant.gravity, dt=0.01)
    return curve.time, curve.mass_flow_rate, curve.poured_mass


@pytest.mark.parametrize("c", [0.26, 0.32, 0.40])
def test_a_steady_rate_and_a_total_come_back_through_the_forward_model(plant: Plant, c: float) -> None:
    target = FlowTarget(2500.0, 10.0, 250000.0)
    plan = plan_pour(plant, CHARGE, c, target)
    assert not plan.unmet, plan.unmet
    t, rate, poured = _forward(plant, plan.time, plan.tilt, c)
    rms = rms_rate_error_percent(t, rate, target, plan.flow_start, plan.steady)
    print(f"c {c}: steady {plan.steady[1] - plan.steady[0]:.0f} s, forward RMS {rms:.2f} %, poured "
          f"{poured[-1] / 1e3:.2f} t")
    assert rms < 1.0
    assert poured[-1] == pytest.approx(250000.0, rel=0.002)
    # the ramp: from 0 to the rate in its 10 s (within the first seconds' tilt-rate limit)
    at_5 = float(np.interp(plan.flow_start + 5.0, t, rate))
    assert 0.2 * 2500 < at_5 < 0.8 * 2500
    # the ladle back upright at the end, the flow stopped
    assert plan.tilt[-1] == 0.0 and rate[-1] == 0.0


def test_a_profile_table_is_followed(plant: Plant) -> None:
    target = FlowTarget(profile=((0.0, 0.0), (10.0, 1500.0), (40.0, 1500.0), (50.0, 3000.0)), total=200000.0)
    plan = plan_pour(plant, CHARGE, 0.32, target)
    assert not plan.unmet, plan.unmet
    t, rate, _ = _forward(plant, plan.time, plan.tilt, 0.32)
    for at, want in ((25.0, 1500.0), (45.0, 2250.0), (60.0, 3000.0)):
        assert float(np.interp(plan.flow_start + at, t, rate)) == pytest.approx(want, rel=0.03), at


def test_the_whole_charge_is_tipped_out_never_above_the_rate(plant: Plant) -> None:
    plan = plan_pour(plant, CHARGE, 0.32, FlowTarget(2500.0, 10.0))
    # near the empty angle the head is bounded by the depth held: the rate stays the same from
    # ~81.5 to 84.7 deg, which the tilt must cross faster than the drives can (a dip, said)
    assert len(plan.unmet) <= 1, plan.unmet
    for unmet in plan.unmet:
        assert "short of the target" in unmet and "tilt rate limit" in unmet, unmet
        at = plan.flow_start + float(unmet.split(" at ")[1].split(" s ")[0])
        assert float(np.interp(at, plan.time, plan.hm_mass)) < 0.1 * CHARGE
    assert plan.poured == pytest.approx(CHARGE, rel=1e-4)
    # tipped out as far as the crane's loads stay physical (the twin's friction model holds)
    assert float(plan.tilt.max()) == pytest.approx(tip_out_limit(plant)) and 95.0 < math.degrees(plan.tilt.max()) < 110
    _, rate, _ = _forward(plant, plan.time, plan.tilt, 0.32)
    # the last tonnes too drain at the lip's rate for the depth left: never above the target
    print(f"max {rate.max():.0f} kg/s")
    assert rate.max() <= 2500.0 * 1.01


def test_the_tilt_rate_and_the_drives_stay_within_their_limits(plant: Plant) -> None:
    plan = plan_pour(plant, CHARGE, 0.32, FlowTarget(4000.0, 10.0))
    rates = np.abs(np.diff(plan.tilt)) / np.diff(plan.time)
    limits = np.array([max_tilt_rate(float(th), plant) for th in plan.tilt[:-1]])
    assert np.all(rates <= limits * (1 + 1e-9) + 1e-12)
    assert np.all(rates <= plant.crane.max_tilt_rate * (1 + 1e-9))
    assert plan.commands.clamped == 0


def test_what_cannot_be_met_is_said(plant: Plant) -> None:
    too_fast = plan_pour(plant, CHARGE, 0.32, FlowTarget(30000.0, 5.0))
    assert any("even the tilt limit" in u and "too high for the lip" in u for u in too_fast.unmet), too_fast.unmet
    sudden = plan_pour(plant, CHARGE, 0.32, FlowTarget(2500.0, 0.0, 200000.0))
    assert any("short of the target" in u for u in sudden.unmet), sudden.unmet
    more = plan_pour(plant, CHARGE, 0.32, FlowTarget(2500.0, 10.0, 400000.0))
    assert any("more than the charge" in u for u in more.unmet) and more.poured == pytest.approx(CHARGE, rel=1e-4)
    # a crane that could tilt fast: then a small ladle's last tonnes cannot keep a high rate
    nimble = dataclasses.replace(plant, crane=dataclasses.replace(plant.crane, max_tilt_rate=math.radians(60.0)))
    small = plan_pour(nimble, 30000.0, 0.32, FlowTarget(3000.0, 1.0, 29500.0))
    assert any("even the tilt limit" in u and "the ladle nearly empty" in u for u in small.unmet), small.unmet


@pytest.mark.parametrize("kwargs, message", [
    ({"rate": 0.0}, "target rate"), ({"rate": -5.0}, "target rate"), ({"ramp_s": -1.0}, "ramp"),
    ({"total": 0.0}, "total"), ({"profile": ((1.0, 100.0), (2.0, 200.0))}, "start at 0"),
    ({"profile": ((0.0, 100.0), (0.0, 200.0))}, "increase"), ({"profile": ((0.0, math.nan), (1.0, 1.0))}, "finite"),
])
def test_bad_targets_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(InputError, match=message):
        FlowTarget(**kwargs)
