"""The pouring controller on a model ladle (the flow model at a c of its own, the tilt following
the command exactly): it holds the rate with a wrong c once told the right one, stops at the
total, and tilts back on disable, an alarm, stale inputs, NaN targets and a flow held too high."""

from __future__ import annotations

import itertools
import math
from typing import Any

import pytest

from ladle_twin_ros.core.flow import FlowModel
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour_control import (
    ControllerSettings,
    ControlOutput,
    ControlState,
    PourController,
    PourTarget,
)
from ladle_twin_ros.core.validation import InputError

CHARGE = 331500.0
DT = 0.1


class _Ladle:
    """A ladle pouring at ``c``; its tilt is what the controller asked for last."""

    def __init__(self, plant: Plant, c: float) -> None:
        self.plant = plant
        self.flow = FlowModel(tables_for(plant), c, CHARGE / plant.hm_density, plant.ladle.lip_radius, plant.gravity)
        self.t, self.tilt = 0.0, 0.0

    def run(self, controller: PourController, target: PourTarget | None, seconds: float, c: float,
            **kwargs: object) -> list[tuple[float, ControlOutput, float]]:
        """(time, output, flow kg/s) every tick for ``seconds``."""
        log = []
        for _ in range(round(seconds / DT)):
            hm = self.flow.state.volume * self.plant.hm_density
            out = controller.step(self.t, self.tilt, self.t, hm, self.t, c, target, **kwargs)  # type: ignore[arg-type]
            self.t += DT
            self.tilt = out.tilt
            state = self.flow.step(self.t, self.tilt)
            log.append((self.t, out, state.flow_rate * self.plant.hm_density))
        return log


def test_it_holds_the_rate_and_stops_at_the_total(plant: Plant) -> None:
    ladle = _Ladle(plant, 0.26)
    controller = PourController(plant, CHARGE, 0.26)
    log = ladle.run(controller, PourTarget(2500.0, 200000.0, True), 200.0, 0.26)
    states = [out.state for _, out, _ in log]
    assert ControlState.POURING in states and states[-1] == ControlState.DONE
    start = next(t for t, out, _ in log if out.state == ControlState.POURING)
    steady = [q for t, out, q in log if out.state == ControlState.POURING and t > start + 20.0]
    rms = math.sqrt(sum((q - 2500.0) ** 2 for q in steady) / len(steady)) / 2500.0
    poured = CHARGE - ladle.flow.state.volume * plant.hm_density
    print(f"steady RMS {100 * rms:.2f} %, poured {poured / 1e3:.2f} t")
    assert rms < 0.01 and poured == pytest.approx(200000.0, rel=0.005)
    assert log[-1][1].reason == "the total 200.0 t reached" and ladle.tilt == 0.0


def test_the_poured_mass_feedback_makes_up_for_a_wrong_c(plant: Plant) -> None:
    """The controller told c = 0.32 of a ladle pouring at 0.26 (no estimate): the feedback on
    the poured mass still brings the total and, after a while, the rate, as long as the rate it
    then asks for (about 3080 kg/s here: it believes the ladle pours more) is within its maximum."""
    ladle = _Ladle(plant, 0.26)
    controller = PourController(plant, CHARGE, 0.32, ControllerSettings(max_pour_rate=4000.0))
    log = ladle.run(controller, PourTarget(2500.0, 200000.0, True), 200.0, 0.32)
    late = [q for t, out, q in log if out.state == ControlState.POURING and t > 60.0]
    assert abs(sum(late) / len(late) - 2500.0) < 0.02 * 2500.0
    assert CHARGE - ladle.flow.state.volume * plant.hm_density == pytest.approx(200000.0, rel=0.01)


def _pouring(plant: Plant) -> tuple[_Ladle, PourController]:
    ladle = _Ladle(plant, 0.32)
    controller = PourController(plant, CHARGE, 0.32)
    ladle.run(controller, PourTarget(2500.0, 0.0, True), 40.0, 0.32)
    assert controller.state == ControlState.POURING
    return ladle, controller


@pytest.mark.parametrize("case, target, kwargs, reason", [
    ("disable", PourTarget(2500.0, 0.0, False), {}, "disabled"),
    ("no target", None, {}, "disabled"),
    ("NaN rate", PourTarget(math.nan, 0.0, True), {}, "not a rate and a total"),
    ("negative total", PourTarget(2500.0, -1.0, True), {}, "not a rate and a total"),
    ("alarm", PourTarget(2500.0, 0.0, True), {"alarm": "comparator_node ERROR"}, "alarm: comparator_node ERROR"),
    ("flow too high", PourTarget(2500.0, 0.0, True), {"measured_rate": 3500.0}, "stayed above 3000"),
])
def test_it_tilts_back_and_says_why(plant: Plant, case: str, target: PourTarget | None, kwargs: dict[str, Any],
                                    reason: str) -> None:
    ladle, controller = _pouring(plant)
    tilt = ladle.tilt
    log = ladle.run(controller, target, 60.0, 0.32, **kwargs)
    first = log[0][1]
    if case != "flow too high":  # that one waits rate_hold_s
        assert first.state == ControlState.STOPPING and first.tilt < tilt and first.rate == 0.0
    assert log[-1][1].state == ControlState.ABORTED and reason in log[-1][1].reason, log[-1][1]
    assert ladle.tilt == 0.0
    # back at the limit rate, no faster
    tilts = [tilt] + [out.tilt for _, out, _ in log]
    assert max(a - b for a, b in itertools.pairwise(tilts)) <= plant.crane.max_tilt_rate * DT + 1e-9


def test_stale_inputs_tilt_back(plant: Plant) -> None:
    ladle, controller = _pouring(plant)
    hm = ladle.flow.state.volume * plant.hm_density
    out = controller.step(ladle.t, ladle.tilt, ladle.t - 2.0, hm, ladle.t, 0.32, PourTarget(2500.0, 0.0, True))
    assert out.state == ControlState.STOPPING and "stale or bad inputs (tilt)" in out.reason
    fresh = PourController(plant, CHARGE, 0.32)
    out = fresh.step(0.0, math.nan, 0.0, CHARGE, 0.0, 0.32, PourTarget(2500.0, 0.0, True))
    assert out.state == ControlState.IDLE and out.tilt == 0.0  # never starts on bad inputs


def test_it_never_asks_above_the_maximum_rate(plant: Plant) -> None:
    ladle = _Ladle(plant, 0.26)
    controller = PourController(plant, CHARGE, 0.40, ControllerSettings(max_pour_rate=2000.0))
    log = ladle.run(controller, PourTarget(5000.0, 150000.0, True), 150.0, 0.40)
    assert max(out.rate for _, out, _ in log) <= 2000.0


def test_bad_settings_are_refused() -> None:
    with pytest.raises(InputError, match="max_pour_rate"):
        ControllerSettings(max_pour_rate=0.0)
    with pytest.raises(InputError, match="gain"):
        ControllerSettings(gain=-1.0)


def test_after_a_stop_only_a_new_enable_starts_a_pour(plant: Plant) -> None:
    ladle, controller = _pouring(plant)
    ladle.run(controller, PourTarget(2500.0, 0.0, True), 30.0, 0.32, alarm="flow_node ERROR")
    assert controller.state == ControlState.ABORTED
    # the alarm gone but the target still enabled: it stays stopped, saying why
    log = ladle.run(controller, PourTarget(2500.0, 0.0, True), 5.0, 0.32)
    assert log[-1][1].state == ControlState.ABORTED and "flow_node ERROR" in log[-1][1].reason
    ladle.run(controller, PourTarget(2500.0, 0.0, False), 1.0, 0.32)  # disarmed
    log = ladle.run(controller, PourTarget(2500.0, 0.0, True), 20.0, 0.32)
    assert log[-1][1].state == ControlState.POURING and ladle.tilt > 0.3


def test_the_twin_reading_ages_with_a_silent_twin_and_takes_a_finite_estimate() -> None:
    from ladle_twin_ros.core.pour_control import twin_reading

    fresh = twin_reading(now=100.0, silent_for=0.1, pour_stamp=99.7, remaining_mass=2e5, c_default=0.32)
    assert (fresh.tilt_time, fresh.hm_mass, fresh.hm_time, fresh.c) == (99.7, 2e5, 99.7, 0.32)
    silent = twin_reading(now=100.0, silent_for=5.0, pour_stamp=99.7, remaining_mass=2e5, c_default=0.32)
    assert silent.tilt_time == 95.0  # aged by the wall time since it last spoke
    estimated = twin_reading(100.0, 0.1, 99.7, 2e5, 0.32, estimate=(99.5, 1.9e5, 0.35))
    assert (estimated.hm_mass, estimated.hm_time, estimated.c) == (1.9e5, 99.5, 0.35)
    nan = twin_reading(100.0, 0.1, 99.7, 2e5, 0.32, estimate=(99.5, 1.9e5, math.nan))
    assert (nan.hm_mass, nan.c) == (2e5, 0.32)


def test_a_new_charge_waits_for_the_last_ones_tilt_back(plant: Plant) -> None:
    from ladle_twin_ros.core.pour_control import ChargePours, ControlState

    made: list[float] = []

    def make(initial: float) -> PourController:
        made.append(initial)
        return PourController(plant, initial, 0.32, ControllerSettings(), 0.1)

    pours = ChargePours(make)
    pours.charge_seen(1, 0.0)  # not weighed yet
    assert made == []
    pours.charge_seen(1, 3e5)
    assert pours.charge_id == 1 and made == [3e5]
    first = pours.controller
    assert first is not None
    first.state = ControlState.STOPPING  # tilting back
    pours.charge_seen(2, 2.9e5)
    assert pours.controller is first and pours.charge_id == 1
    pours.stepped(first.step(1.0, 0.2, 1.0, 1e5, 1.0, 0.32, None))
    assert pours.controller is first  # still tilting back
    first.state = ControlState.DONE
    pours.stepped(first.step(1.1, 0.0, 1.1, 1e5, 1.1, 0.32, None))
    assert pours.charge_id == 2 and made == [3e5, 2.9e5]
