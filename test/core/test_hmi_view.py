"""A crane's HMI values as plain calls: alarms on the messages' time, staleness on the wall's."""

from __future__ import annotations

import math
from typing import Any

import pytest

from ladle_twin_ros.core.alarms import AlarmLimits
from ladle_twin_ros.core.hmi_view import DIAGNOSTICS_SILENT, STALE_LEVEL, CraneView
from ladle_twin_ros.core.plant import load_plant

PLANT = load_plant()
LIMITS = AlarmLimits(max_pour_rate=5000.0, max_weight_error_percent=5.0, hold_time=2.0, stale_after=3.0)
HOOKS = PLANT.crane.main_hook_mass, PLANT.crane.aux_hook_mass
FULL = HOOKS[0] + 0.6 * (PLANT.ladle.empty_mass + 300e3), HOOKS[1] + 0.4 * (PLANT.ladle.empty_mass + 300e3)


def _pour(view: CraneView, t: float, rate: float, wall: float) -> dict[str, object]:
    return view.pour(t, math.radians(40.0), rate, 1e3, 299e3, 300e3, True, 1, wall)


def test_the_pour_rate_alarm_rises_after_the_hold_on_the_messages_time() -> None:
    view = CraneView(PLANT, LIMITS)
    assert _pour(view, 10.0, 6000.0, wall=0.0)["Alarms/PourRateHigh"] is False
    assert _pour(view, 11.9, 6000.0, wall=0.1)["Alarms/PourRateHigh"] is False
    values = _pour(view, 12.0, 6000.0, wall=0.2)  # held 2 s of stamps, whatever the wall clock did
    assert values["Alarms/PourRateHigh"] is True and values["TiltAngle"] == pytest.approx(40.0)
    assert _pour(view, 12.1, 100.0, wall=0.3)["Alarms/PourRateHigh"] is False


def test_the_weight_error_alarm_and_the_means_passed_on_as_nan() -> None:
    view = CraneView(PLANT, LIMITS)
    first = view.comparison(10.0, 300e3, 280e3, 6.0, math.nan, math.nan, wall=0.0)
    assert math.isnan(first["MeanWeightError"]) and first["Alarms/WeightErrorHigh"] is False
    assert view.comparison(12.5, 300e3, 280e3, 6.0, 6.0, 6.0, wall=0.1)["Alarms/WeightErrorHigh"] is True


def test_inputs_are_stale_without_twin_outputs_or_with_a_stale_node() -> None:
    view = CraneView(PLANT, LIMITS)
    assert view.check_stale(wall=0.0)["Alarms/InputsStale"] is True  # nothing heard yet
    _pour(view, 10.0, 100.0, wall=1.0)
    assert view.check_stale(wall=3.9)["Alarms/InputsStale"] is False
    assert view.check_stale(wall=4.1)["Alarms/InputsStale"] is True
    _pour(view, 11.0, 100.0, wall=5.0)
    view.health([("flow_node", 0, "running")], wall=5.0)
    assert view.check_stale(wall=5.5)["Alarms/InputsStale"] is False
    silent = view.check_stale(wall=5.0 + DIAGNOSTICS_SILENT + 0.1)
    assert silent["Health/flow_nodeLevel"] == STALE_LEVEL and "no diagnostics for" in silent["Health/flow_nodeMessage"]
    assert view.check_stale(wall=5.0 + DIAGNOSTICS_SILENT + 0.2).get("Health/flow_nodeLevel") is None  # said once


def test_a_node_in_error_is_a_twin_fault() -> None:
    view = CraneView(PLANT, LIMITS)
    assert view.health([], wall=0.0) == {}
    values = view.health([("crane_model_node", 2, "loop closure error")], wall=0.0)
    assert values["Alarms/TwinFault"] is True and values["Health/crane_model_nodeLevel"] == 2


def test_the_charge_state_follows_the_ladle_and_is_sent_on_change_only() -> None:
    view = CraneView(PLANT, LIMITS)
    states = [view.cells(t, *HOOKS).get("ChargeState") for t in (0.0, 0.1)]
    hooked = [view.cells(t, *FULL).get("ChargeState") for t in (1.0, 1.1)]
    assert states[0] is not None and states[1] is None
    assert hooked[0] is not None and hooked[0] != states[0] and hooked[1] is None


def test_a_summary_heard_again_counts_once() -> None:
    view = CraneView(PLANT, LIMITS)
    args = (300e3, 298e3, 1.5, 1.4, 0.31, False)
    assert view.summary(1, 100.0, *args)["ChargeCount"] == 1
    assert view.summary(1, 100.0, *args)["ChargeCount"] == 1  # a restarted HMI hears the shift again
    assert view.summary(2, 400.0, *args)["ChargeCount"] == 2


def test_each_ladle_named_gets_its_c_and_a_drift_alarm() -> None:
    """L04's c falls 0.02 a charge: CDrift rises by its fourth charge and its next charge's c follows
    the fall; L07 only scatters. Incomplete or joined charges, or one without a fit, say nothing of c."""
    view = CraneView(PLANT, LIMITS)
    seen: dict[str, Any] = {}
    for k in range(5):
        for ladle, c in (("L04", 0.34 - 0.02 * k), ("L07", 0.30 + (0.003 if k % 2 else -0.003))):
            seen.update(view.summary(k + 1, 100.0 * k + (50.0 if ladle == "L07" else 0.0), 300e3, 298e3, 1.0, 1.0,
                                     c, False, ladle_id=ladle))
        if k == 3:
            assert seen["Ladles/L04/CDrift"] is True
    assert seen["Ladles/L04/Charges"] == 5 and seen["Ladles/L04/OptimumC"] == pytest.approx(0.26)
    assert seen["Ladles/L04/NextC"] == pytest.approx(0.24, abs=0.005)
    assert seen["Ladles/L07/CDrift"] is False and seen["Ladles/L07/NextC"] == pytest.approx(0.30, abs=0.003)
    for skipped in ({"incomplete": True}, {"joined": True}, {"optimum_c": math.nan}):
        args: dict[str, Any] = {"charge_id": 9, "start": 900.0, "initial": 3e5, "poured": 3e5, "mean_percent": 1.0,
                                "mean_first75_percent": 1.0, "optimum_c": 0.2, "incomplete": False,
                                "ladle_id": "L09", **skipped}
        assert not [k for k in view.summary(**args) if k.startswith("Ladles/")]


def test_the_historys_ladles_show_from_the_start_and_a_charge_heard_again_is_one() -> None:
    view = CraneView(PLANT, LIMITS)
    shown = view.known_ladles({"L02": [(100.0, 0.31), (400.0, 0.30)], "L03": [(250.0, 0.33)]})
    assert shown["Ladles/L02/Charges"] == 2 and shown["Ladles/L02/OptimumC"] == pytest.approx(0.30)
    assert shown["Ladles/L03/NextC"] == pytest.approx(0.33)
    # the history's last L02 charge heard again on twin/charges (its end: 400 s), then a new one
    again = view.summary(7, 100.0, 3e5, 3e5, 1.0, 1.0, 0.30, False, ladle_id="L02", end=400.0)
    assert again["Ladles/L02/Charges"] == 2
    assert view.summary(8, 700.0, 3e5, 3e5, 1.0, 1.0, 0.29, False, ladle_id="L02", end=900.0)[
        "Ladles/L02/Charges"] == 3
