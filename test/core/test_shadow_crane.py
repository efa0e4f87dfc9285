"""The crane model's rules as plain calls, fed in the orders the DDS graph can deliver the streams
(test/test_crane_model_node.py sends some of them through a real node)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from ladle_twin_ros.core.charges import NEW_LADLE
from ladle_twin_ros.core.crane_model import DriveCommand
from ladle_twin_ros.core.friction import FrictionTerms
from ladle_twin_ros.core.kinematics import commands_from_tilt
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.core.shadow_crane import MAX_CATCH_UP, ModelSample, ShadowCrane

PLANT = load_plant()
HOOKS = PLANT.crane.main_hook_mass, PLANT.crane.aux_hook_mass
LADLE = PLANT.ladle.empty_mass + 300e3
FULL = HOOKS[0] + LADLE, HOOKS[1]  # upright: the aux hook carries none of it (Eq. 8 at 0 deg)
WAIT = 1.0  # s of wall time a command waits for load cells
HOIST = 1  # main hoist rope, m: 100 rpm moves it about 0.8 m/s
RUN = DriveCommand(main_hoist_rpm=100.0)
STOP = DriveCommand()


@pytest.fixture
def crane() -> Iterator[ShadowCrane]:
    shadow = ShadowCrane(PLANT, time_step=0.005, publish_period=0.1, cells_wait=WAIT)
    try:
        yield shadow
    finally:
        shadow.close()


def _kinds(crane: ShadowCrane) -> list[str]:
    return [kind for kind, _ in crane.rejections]


def _lost_state_at(crane: ShadowCrane) -> float | None:
    return crane.lost_state_at  # read anew each time (mypy would narrow the attribute)


def _stamps(samples: list[ModelSample]) -> list[float]:
    return [s.time for s in samples]


def test_a_command_acts_at_its_stamp_not_when_it_comes(crane: ShadowCrane) -> None:
    crane.tick(10.0, 0.0, wall=0.0)
    crane.add_command(10.0, RUN, wall=0.0)
    out = crane.tick(12.0, 0.2, wall=0.0)  # the model trails the clock by 0.2 s
    assert crane.model_time == pytest.approx(11.8)
    assert _stamps(out) == sorted(_stamps(out)) and out[-1].time == pytest.approx(11.8)
    out += crane.add_command(11.9, STOP, wall=0.0)  # late by less than the trail
    out += crane.tick(13.0, 0.2, wall=0.0)
    assert "late_command" not in _kinds(crane)
    # the hoist ran from 10.0 s to 11.9 s (1.9 s at about 0.8 m/s), then stood
    moved = out[-1].state.position[HOIST] - out[0].state.position[HOIST]
    assert moved == pytest.approx(-PLANT.crane.rope_speed(100.0) * (11.9 - out[0].time), rel=0.05)
    assert crane.model.command == STOP


def test_a_command_older_than_the_model_is_applied_at_once_and_said(crane: ShadowCrane) -> None:
    crane.tick(10.0, 0.0, wall=0.0)
    crane.tick(12.0, 0.0, wall=0.0)
    crane.add_command(11.0, RUN, wall=0.0)
    assert _kinds(crane) == ["late_command"]
    assert crane.model.command == RUN


def test_nan_is_rejected_and_the_last_good_command_held(crane: ShadowCrane) -> None:
    crane.tick(10.0, 0.0, wall=0.0)
    crane.add_command(10.0, RUN, wall=0.0)
    crane.add_command(10.5, DriveCommand(main_hoist_rpm=math.nan), wall=0.0)
    crane.tick(11.0, 0.0, wall=0.0)
    assert _kinds(crane) == ["non_finite_command"]
    assert crane.model.command == RUN
    assert crane.add_cells(11.0, math.nan, HOOKS[1], wall=0.0) == []  # weighs nothing, tells no ladle
    assert crane.ladles.current is None


def test_a_command_beyond_the_drive_limits_is_clamped_and_counted(crane: ShadowCrane) -> None:
    crane.tick(10.0, 0.0, wall=0.0)
    crane.add_command(10.0, DriveCommand(main_hoist_rpm=1e4), wall=0.0)
    assert _kinds(crane) == ["clamped_command"] and crane.clamped == 1
    assert crane.model.command.main_hoist_rpm == PLANT.crane.max_hoist_rpm


def test_a_new_ladle_hooked_ahead_of_the_model_leaves_earlier_commands_on_time(crane: ShadowCrane) -> None:
    """The hook's sample comes before a command stamped 0.1 s earlier: the fresh crane is built
    when the model steps to the hook, so the command still acts at its stamp (not "late")."""
    crane.tick(10.0, 0.2, wall=0.0)
    crane.add_cells(10.0, *HOOKS, wall=0.0)
    crane.add_command(10.0, STOP, wall=0.0)
    out = crane.tick(12.0, 0.2, wall=0.0)
    out += crane.add_cells(12.0, *FULL, wall=0.0)  # a ladle, 0.2 s ahead of the model
    assert crane.next_hook == pytest.approx(12.0)
    out += crane.add_command(11.9, RUN, wall=0.0)
    out += crane.tick(13.0, 0.2, wall=0.0)
    assert "late_command" not in _kinds(crane)
    assert _stamps(out) == sorted(_stamps(out))
    assert crane.origin == pytest.approx(12.0) and crane.next_hook is None  # the fresh crane's
    assert crane.model.command == RUN  # held across the new ladle


def test_a_command_past_the_hook_that_comes_first_waits_for_the_load_cells(crane: ShadowCrane) -> None:
    """A command stamped after the next ladle's hook arrives before the hook's load cells: it
    waits for them (it is more than 0.9 of the cells' period past the newest), so the old crane
    stops at the hook and the new ladle's crane starts there, as built."""
    as_built = crane.model.state().position[HOIST]
    crane.tick(10.0, 0.0, wall=0.0)
    crane.add_cells(10.0, *HOOKS, wall=0.0)
    crane.add_command(10.0, RUN, wall=0.0)  # the old crane runs its main hoist
    out: list[ModelSample] = []
    for t in (11.9, 12.0, 12.1, 12.2):  # a load cell sample every 0.1 s
        out += crane.add_cells(t, *HOOKS, wall=0.0)
    out += crane.tick(12.0, 0.2, wall=0.0)
    out += crane.add_command(12.5, STOP, wall=0.1)  # stamped after the next hook, here first
    assert [t for t, _ in crane.queued] == [12.5]  # held for the load cells
    out += crane.add_cells(12.3, *FULL, wall=0.2)  # the new ladle, hooked at 12.3 s
    out += crane.add_cells(13.0, *FULL, wall=0.3)
    out += crane.tick(13.0, 0.2, wall=0.3)
    assert not crane.queued and "late_command" not in _kinds(crane)
    assert _stamps(out) == sorted(_stamps(out))
    old = [s.state.position[HOIST] for s in out if 12.0 < s.time <= 12.3]
    new = next(s.state.position[HOIST] for s in out if s.time > 12.3)
    assert old and abs(old[-1] - as_built) > 1.0  # the old crane ran
    assert new == pytest.approx(as_built, abs=0.03)  # the new one is as built, then stopped


def test_load_cells_sparser_than_the_commands_hold_none_of_them(crane: ShadowCrane) -> None:
    """Load cells once a second, commands at 10 Hz: a new ladle can only show in the next sample,
    so a command between two samples is applied as it comes."""
    crane.tick(10.0, 0.0, wall=0.0)
    for t in (10.0, 11.0, 12.0):
        crane.add_cells(t, *FULL, wall=0.0)
    crane.tick(12.0, 0.0, wall=0.0)
    crane.add_command(12.5, RUN, wall=0.0)
    assert not crane.queued and crane.model_time == pytest.approx(12.5)


def test_commands_go_on_without_load_cells_that_stopped(crane: ShadowCrane) -> None:
    """An outage of the load cells holds a command past them for ``cells_wait`` of wall time,
    then lets it through; with no load cells heard in that long, commands are not held at all."""
    crane.tick(10.0, 0.0, wall=0.0)
    for t in (10.0, 10.1, 10.2):
        crane.add_cells(t, *FULL, wall=0.0)
    crane.add_command(11.0, RUN, wall=0.1)
    assert crane.queued
    assert crane.late(wall=0.5) == [] and crane.queued  # still within the wait
    out = crane.late(wall=1.5)
    assert not crane.queued and out and crane.model.command == RUN
    crane.add_command(12.0, STOP, wall=1.6)
    assert not crane.queued and crane.model_time == pytest.approx(12.0)


def test_a_clock_far_ahead_of_the_model_is_skipped_not_stepped(crane: ShadowCrane) -> None:
    crane.tick(10.0, 0.0, wall=0.0)
    crane.tick(10.5, 0.0, wall=0.0)
    out = crane.tick(10.5 + 3 * MAX_CATCH_UP, 0.0, wall=0.0)
    assert _kinds(crane) == ["clock_jump"]
    assert crane.model_time == pytest.approx(10.5 + 3 * MAX_CATCH_UP)
    assert out[0].time >= 10.5 + 2 * MAX_CATCH_UP - 0.2  # only the last MAX_CATCH_UP was stepped


@pytest.mark.parametrize("hoist", [False, True], ids=["angle", "hoist"])
def test_the_model_starts_at_the_clocks_first_tick_whatever_came_before_it(hoist: bool) -> None:
    """A replay's first ``/clock`` tick and its first inputs travel on topics of their own: the
    tick may come after a second of load cells (a ladle hooked in it) and commands. The model's
    steps and states are those it gives when the tick comes first; taken from the first command
    (as it was), they fell 2.5 ms elsewhere, and charge 1 of a shift came out 0.006 points off."""
    inputs: list[tuple[str, float]] = [("cells", 9.001 + 0.1 * k) for k in range(10)]
    inputs += [("command", 9.0025 + 0.1 * k) for k in range(10)]
    inputs.sort(key=lambda item: item[1])

    def run(tick_first: bool) -> list[tuple[float, tuple[float, ...]]]:
        crane = ShadowCrane(PLANT, time_step=0.005, publish_period=0.1, cells_wait=WAIT, hoist=hoist)
        out: list[ModelSample] = []
        try:
            if tick_first:
                out += crane.tick(9.0, 0.0, wall=0.0)
            for kind, t in inputs:  # hooks only, then a ladle hooked at 9.3 s; the hoist runs from 9.2 s
                if kind == "cells":
                    out += crane.add_cells(t, *(HOOKS if t < 9.3 else FULL), wall=0.0)
                else:
                    out += crane.add_command(t, RUN if t > 9.2 else STOP, wall=0.0)
            if not tick_first:
                assert out == [] and crane.model_time is None  # nothing stepped before the clock
                out += crane.tick(9.0, 0.0, wall=0.0)
            out += crane.tick(10.5, 0.0, wall=0.0)
            assert crane.origin is not None and crane.ladles.current is not None
            assert 0.0 <= crane.origin - crane.ladles.current.hooked_at <= 0.005  # its crane from its hook
            return [(s.time, s.state.position) for s in out]
        finally:
            crane.close()

    first, after = run(True), run(False)
    assert [t for t, _ in after] == pytest.approx([t for t, _ in first], abs=1e-9)
    for (_, a), (_, b) in zip(first, after, strict=True):
        assert a == pytest.approx(b, abs=1e-12)


def test_a_ladle_on_the_hooks_from_the_first_sample_is_the_models_own() -> None:
    """Started, or restarted, mid-charge: the ladle heard first is the one the model holds; a
    restarted model says its state was lost until the next ladle's fresh crane."""
    crane = ShadowCrane(PLANT, time_step=0.005, publish_period=0.1, cells_wait=WAIT, lost_state_at=50.0)
    try:
        crane.tick(60.0, 0.0, wall=0.0)
        crane.add_cells(60.0, *FULL, wall=0.0)
        crane.add_cells(61.0, *FULL, wall=0.0)
        crane.tick(62.0, 0.0, wall=0.0)
        assert crane.origin == pytest.approx(60.0) and _lost_state_at(crane) == 50.0
        for t in (62.0, 63.0):  # set down, then the next ladle
            crane.add_cells(t, *HOOKS, wall=0.0)
        for t in (64.0, 65.0):
            crane.add_cells(t, *FULL, wall=0.0)
        crane.tick(66.0, 0.0, wall=0.0)
        assert crane.ladles.current is not None and crane.origin == pytest.approx(crane.ladles.current.hooked_at)
        assert _lost_state_at(crane) is None and len(crane.notes) == 1
    finally:
        crane.close()


def test_the_last_ladles_pour_state_does_not_fill_the_new_one(crane: ShadowCrane) -> None:
    crane.tick(10.0, 0.0, wall=0.0)
    crane.add_pour(10.0, 100e3, 0.0)
    assert crane.model.state().hm_mass == pytest.approx(100e3)
    crane.add_pour(9.0, 250e3, 0.0)  # stamped before the model's start: the last ladle's
    assert crane.model.state().hm_mass == pytest.approx(100e3)
    crane.add_pour(10.5, -1.0, 0.0)
    assert _kinds(crane) == ["bad_pour_state"]


# --- hoist mode: each state of a weighed charge answered before the model steps on ---------------
def _hoist_crane() -> ShadowCrane:
    return ShadowCrane(PLANT, time_step=0.005, publish_period=0.1, cells_wait=WAIT, hoist=True, weigh_window=2.0)


def _weighed(crane: ShadowCrane, until: float) -> list[ModelSample]:
    """A full ladle upright from t = 10 s, load cells every 0.1 s to ``until``, the clock with them."""
    crane.tick(10.0, 0.0, wall=0.0)
    out: list[ModelSample] = []
    for k in range(round((until - 10.0) / 0.1) + 1):
        t = 10.0 + 0.1 * k
        out += crane.add_cells(t, *FULL, wall=0.0)
        out += crane.tick(t, 0.0, wall=0.0)
    return out


def _terms(scale: float) -> tuple[FrictionTerms, ...]:
    return tuple(FrictionTerms(1e5, scale * j.inner_radius * 1e4, scale * j.inner_radius * 1.2e4, 0.1, 0.1,
                               j.velocity_tolerance) for j in PLANT.joints)


def test_hoist_mode_steps_on_from_a_weighed_charges_state_only_with_its_answers() -> None:
    """Before the weighing completes nothing is due and the model follows the clock; from the
    load cell sample that completed it on, the model stops at each state until the flow's HM and
    the friction estimator's terms for that state have come, takes them, and steps on."""
    crane = _hoist_crane()
    try:
        out = _weighed(crane, 13.0)
        assert crane.weighed_by is not None and crane.weighed_by[1] == pytest.approx(12.0, abs=0.11)
        waiting = crane.unanswered
        assert waiting is not None and waiting <= 13.0 + 1e-9 and out[-1].time == pytest.approx(waiting)
        assert crane.tick(14.0, 0.0, wall=0.0) == [] and crane.model_time == pytest.approx(waiting)
        crane.add_cells(14.0, *FULL, wall=0.0)
        assert crane.add_pour(waiting, 250e3, wall=0.0) == []  # the flow's answer, the friction's to come
        more = crane.set_friction_terms(waiting, _terms(2.0), wall=0.0)
        assert more and more[0].time == pytest.approx(waiting + 0.1)  # one state on: the next waits
        assert crane.model.state().hm_mass == pytest.approx(250e3)
        assert crane.model.state().friction_terms == _terms(2.0)
        assert not crane.rejections
    finally:
        crane.close()


def test_hoist_mode_gives_the_same_states_whatever_order_the_answers_come_in() -> None:
    """The flow and the friction estimator answer promptly in one run; in the other the clock and
    the load cells run ahead and the answers come late, friction first: the model's states are
    the same (and the answers matter: other terms give other states)."""
    def run(prompt: bool, scale: float = 1.0) -> list[tuple[float, tuple[float, ...]]]:
        crane = _hoist_crane()
        states: list[ModelSample] = []
        try:
            states += _weighed(crane, 12.5)
            assert crane.weighed_by is not None
            states += crane.add_command(12.5, DriveCommand(aux_hoist_rpm=-40.0), wall=0.0)  # a tilt
            answered: set[float] = set()
            t = 12.5
            while t < 15.0 - 1e-9:
                t += 0.1
                states += crane.add_cells(t, *FULL, wall=0.0)
                states += crane.tick(t, 0.0, wall=0.0)
                if not prompt and t < 14.0:
                    continue  # the answers are late: the model waits at its state
                while crane.unanswered is not None and crane.unanswered not in answered:
                    s = crane.unanswered
                    answered.add(s)
                    hm, terms = 300e3 - 4e4 * (s - 12.0), _terms(scale * (1.0 + s / 10))
                    if prompt:
                        states += crane.add_pour(s, hm, wall=0.0)
                        states += crane.set_friction_terms(s, terms, wall=0.0)
                    else:
                        states += crane.set_friction_terms(s, terms, wall=0.0)
                        states += crane.add_pour(s, hm, wall=0.0)
            # the last state's answers are taken when the model steps on from it
            assert crane.model.state().hm_mass == pytest.approx(hm + 4e4 * 0.1)
            return [(s.time, s.state.position) for s in states]
        finally:
            crane.close()

    prompt, late = run(True), run(False)
    assert [t for t, _ in prompt] == pytest.approx([t for t, _ in late])
    assert prompt[-1][0] > 14.5
    for (_, a), (_, b) in zip(prompt, late, strict=True):
        assert a == pytest.approx(b, abs=1e-12)
    other = run(True, scale=0.2)
    assert max(abs(x - y) for (_, a), (_, b) in zip(prompt, other, strict=True)
               for x, y in zip(a, b, strict=True)) > 1e-6


def test_hoist_mode_waits_for_a_node_answering_a_backlog() -> None:
    """A weighing completes with its window's states unanswered: the flow and the friction
    estimator answer them one by one, together longer than ``cells_wait``. Neither is silent, so
    the model waits for its state's answers (going on without them would make the run depend on
    the machine's pace); the flow then falls silent, and only it is gone without."""
    crane = _hoist_crane()
    try:
        _weighed(crane, 13.0)
        crane.tick(16.0, 0.0, wall=0.0)
        waiting = crane.unanswered
        assert waiting is not None
        for k, wall in enumerate((0.6, 1.2, 1.8, 2.4)):  # the backlog, older than the state waiting
            s = waiting - 0.4 + 0.1 * k
            crane.add_pour(s, 250e3, wall=wall)
            crane.set_friction_terms(s, _terms(1.0), wall=wall)
            assert crane.late(wall=wall + 0.5) == [] and crane.model_time == pytest.approx(waiting)
        assert not crane.rejections
        assert crane.add_pour(waiting, 250e3, wall=2.5) == []  # the flow answers; the estimator works on
        assert crane.late(wall=3.0) == []
        out = crane.set_friction_terms(waiting, _terms(1.0), wall=3.2)
        assert _stamps(out) == pytest.approx([waiting + 0.1]) and not crane.rejections
        # the estimator answers the next state; the flow does not, for longer than cells_wait
        crane.set_friction_terms(waiting + 0.1, _terms(1.0), wall=3.3)
        assert crane.late(wall=4.1) == []
        crane.late(wall=4.3)
        assert _kinds(crane) == ["answer_late"] and crane.answers_lost == {"flow"}
    finally:
        crane.close()


def test_a_model_busy_longer_than_cells_wait_still_waits_for_the_load_cells() -> None:
    """The answers to the model's state come more than ``cells_wait`` after the last load cells
    (a busy graph), then the next clock tick before the load cells it brings (one topic overtakes
    another): the load cells are not late, they are on their way, so the model does not step
    past them (the last ladle past the next one's hook) before it has held a check period."""
    crane = _hoist_crane()
    try:
        _weighed(crane, 13.0)  # the load cells last heard at wall 0
        while (waiting := crane.unanswered) is not None and waiting < 13.0 - 1e-6:
            crane.add_pour(waiting, 250e3, wall=0.0)
            crane.set_friction_terms(waiting, _terms(1.0), wall=0.0)
        assert waiting is not None and waiting == pytest.approx(13.0)
        crane.add_pour(waiting, 250e3, wall=0.6)
        crane.set_friction_terms(waiting, _terms(1.0), wall=1.05)
        crane.tick(14.0, 0.0, wall=1.1)  # the next slice's clock, its load cells still on their way
        assert crane.model_time == pytest.approx(waiting) and not crane.rejections
        assert crane.late(wall=1.3) == [] and crane.model_time == pytest.approx(waiting)
        out = crane.add_cells(13.1, *FULL, wall=1.3)
        assert _stamps(out) == pytest.approx([13.1])  # as far as they came, the next state due
        crane.add_pour(13.1, 250e3, wall=1.4)
        crane.set_friction_terms(13.1, _terms(1.0), wall=1.4)
        assert crane.late(wall=2.2) == [] and crane.model_time == pytest.approx(13.1)
        assert _stamps(crane.late(wall=2.4)) == pytest.approx([13.2])  # then the outage is one
        assert not crane.rejections
    finally:
        crane.close()


def test_each_state_waits_for_its_answers_afresh() -> None:
    """The last ladle's crane waits at a state when the ladle is set down and the next one hooked:
    that wait ends with its fresh crane, and the next ladle's first due state waits its own
    ``cells_wait``, not what is left of the last one's."""
    crane = _hoist_crane()
    try:
        _weighed(crane, 13.0)
        while (waiting := crane.unanswered) is not None and waiting < 13.0 - 1e-6:
            crane.add_pour(waiting, 250e3, wall=0.0)
            crane.set_friction_terms(waiting, _terms(1.0), wall=0.0)
        crane.tick(13.1, 0.0, wall=0.0)  # the state at 13.0 s waits from here
        crane.add_cells(13.1, *HOOKS, wall=0.5)  # set down
        t = 13.2
        while t < 15.6:  # the next ladle, weighed over 2 s
            crane.add_cells(t, *FULL, wall=0.5)
            crane.tick(t, 0.0, wall=0.5)
            t += 0.1
        first = crane.unanswered
        assert first is not None and crane.weighed_by is not None and first >= crane.weighed_by[1] - 1e-6
        crane.add_pour(first, 250e3, wall=1.2)
        out = crane.set_friction_terms(first, _terms(1.0), wall=1.2)
        assert out and not crane.rejections and not crane.answers_lost
    finally:
        crane.close()


def test_the_last_ladles_states_before_the_next_hook_take_their_answers_whenever_they_come() -> None:
    """A ladle pours, and the next is hooked straight after it (a splice): the flow follows the
    last ladle up to the hook, so the states stamped before it are the last charge's and wait for
    its answers, also those answered only after the new ladle's load cells came (a DDS graph and
    the in-process run hear the streams in other orders; the answers must not be judged by how far
    the load cells have come meanwhile)."""
    def cells(hm: float) -> tuple[float, float]:
        return HOOKS[0] + PLANT.ladle.empty_mass + hm, HOOKS[1]

    crane = _hoist_crane()
    try:
        _weighed(crane, 12.0)
        t = 12.0
        while t < 14.0 - 1e-9:  # pouring: the flow and the friction estimator answer at once
            t += 0.1
            crane.add_cells(t, *cells(300e3 - 8e4 * (t - 12.0)), wall=0.0)
            crane.tick(t, 0.0, wall=0.0)
            while (s := crane.unanswered) is not None and s < t - 1e-6:
                crane.add_pour(s, 300e3 - 8e4 * (s - 12.0), wall=0.0)
                crane.set_friction_terms(s, _terms(1.0), wall=0.0)
        waiting = crane.unanswered
        assert waiting is not None and waiting == pytest.approx(14.0)
        crane.add_cells(14.1, *FULL, wall=0.0)  # the next ladle, before the answers to 14.0 s
        current = crane.ladles.current
        assert current is not None and current.charge_id == 2 and crane.ladles.charges[-1].end_reason == NEW_LADLE
        crane.tick(14.1, 0.0, wall=0.0)
        assert crane.model_time == pytest.approx(waiting)  # still waiting for the last ladle's answers
        crane.add_pour(waiting, 123e3, wall=0.0)
        out = crane.set_friction_terms(waiting, _terms(3.0), wall=0.0)
        # the last ladle's crane stepped to the hook with them, then the new ladle's fresh crane
        assert _stamps(out) == pytest.approx([14.1]) and out[0].state.hm_mass == pytest.approx(123e3)
        assert out[0].state.friction_terms == _terms(3.0)
        assert crane.model_time == pytest.approx(14.1) and not crane.rejections
    finally:
        crane.close()


def test_a_takeover_on_the_way_steps_the_new_crane_to_the_clock_time_asked() -> None:
    """The load cells of a ladle met tilted stop short of the takeover (one ``JOIN_WINDOW`` after
    the first); once they are late the model steps on to the clock's time through the takeover:
    the crane taken over starts a time of its own and is stepped to that clock time, not as far
    past the takeover as the old crane had to go (that put a later command after where it acts)."""
    cells = _tilted_cells(lambda t: 50.0, 150e3)
    crane = _hoist_crane()
    try:
        crane.tick(10.0, 0.0, wall=0.0)
        for t in np.arange(10.0, 10.95, 0.1):
            crane.add_cells(float(t), *cells(float(t)), wall=0.0)
        crane.tick(11.3, 0.0, wall=0.1)  # held short of the takeover for the load cells
        assert crane.model_time is not None and crane.model_time < 11.0 and not crane.notes
        out = crane.late(wall=WAIT + 1.0)  # late: through the takeover to the clock's time
        assert any("taken over" in n for n in crane.notes)
        assert crane.model_time == pytest.approx(11.3) and _stamps(out)[-1] == pytest.approx(11.3)
    finally:
        crane.close()


def test_hoist_mode_waits_for_the_load_cells_and_gives_up_on_a_silent_node() -> None:
    """The model steps no further than the load cells came (a new ladle or a weighing could show
    there) until they are ``cells_wait`` late; an answer that does not come in that long is gone
    without, said once, and not waited for again until it comes."""
    crane = _hoist_crane()
    try:
        _weighed(crane, 13.0)
        crane.tick(16.0, 0.0, wall=0.0)
        waiting = crane.unanswered
        assert waiting is not None
        crane.add_pour(waiting, 250e3, wall=0.0)  # the friction estimator is down
        assert crane.late(wall=0.5) == [] and crane.model_time == pytest.approx(waiting)
        out = crane.late(wall=1.6)
        assert _kinds(crane) == ["answer_late"] and "friction estimator" in crane.rejections[0][1]
        assert crane.answers_lost == {"friction estimator"}
        # then only the flow is waited for, at the next state (the load cells, stopped at 13.0 s,
        # are late too)
        assert _stamps(out) == pytest.approx([waiting + 0.1])
        s = crane.unanswered
        assert s is not None and s == pytest.approx(waiting + 0.1)
        crane.add_pour(s, 249e3, wall=1.7)
        assert crane.unanswered == pytest.approx(s + 0.1)
        crane.set_friction_terms(s + 0.1, _terms(1.5), wall=1.8)  # it answers again
        assert not crane.answers_lost and any("again" in n for n in crane.notes)
    finally:
        crane.close()


def _tilted_cells(deg: Callable[[float], float], hm_mass: float) -> Callable[[float], tuple[float, float]]:
    """The load cells of a ladle holding ``hm_mass`` at ``deg(t)`` degrees (Eq. 8-9)."""
    loads = LoadModel(PLANT)

    def cells(t: float) -> tuple[float, float]:
        f = loads.loads(math.radians(deg(t)), hm_mass / PLANT.hm_density)
        return HOOKS[0] + 2.0 * f.main_hook_force / PLANT.gravity, HOOKS[1] + f.aux_hook_force / PLANT.gravity
    return cells


@pytest.mark.parametrize("rate", [0.0, 2.0])
def test_hoist_mode_takes_a_ladle_met_tilted_over_where_its_hooks_tell(rate: float) -> None:
    """The twin starts with a ladle at 50 deg on the hooks, tilting on at ``rate`` deg/s: one
    ``JOIN_WINDOW`` after the first load cells, the crane is taken over at the tilt the hooks'
    split tells, carried to then by the hoists' commands (without: ``rate`` / 2 deg behind), with
    the HM they weigh; its tracker meets the ladle tilted, so the charge is joined, and its states
    wait for their answers from the join's weighing on. An upright ladle is the model's as built."""
    def deg(t: float) -> float:
        return 50.0 + rate * (t - 10.0)

    cells = _tilted_cells(deg, 150e3)
    plan = commands_from_tilt(np.arange(10.0, 14.0, 0.1), np.radians([deg(t) for t in np.arange(10.0, 14.0, 0.1)]),
                              PLANT)
    crane = _hoist_crane()
    try:
        crane.tick(10.0, 0.0, wall=0.0)
        for k, t in enumerate(plan.time[:-1]):
            crane.add_cells(float(t), *cells(float(t)), wall=0.0)
            crane.add_command(float(t), DriveCommand(float(plan.main_hoist_rpm[k]), float(plan.aux_hoist_rpm[k])),
                              wall=0.0)
            crane.tick(float(t), 0.0, wall=0.0)
            if crane.unanswered is not None:  # the flow and the friction estimator answer at once
                crane.add_pour(crane.unanswered, 150e3, wall=0.0)
                crane.set_friction_terms(crane.unanswered, _terms(1.0), wall=0.0)
            if t == pytest.approx(11.2):  # taken over at 11.0
                assert math.degrees(crane.model.tilt()) == pytest.approx(deg(11.2), abs=0.15)
                assert crane.model.state().hm_mass == pytest.approx(150e3, rel=1e-6)
        ladle = crane.ladles.current
        assert ladle is not None and ladle.joined and crane.weighed_by is not None
        assert any("taken over" in note for note in crane.notes)
        assert crane.model_time is not None and crane.model_time > 13.5
        assert math.degrees(crane.model.tilt()) == pytest.approx(deg(crane.model_time), abs=0.3)
    finally:
        crane.close()
    upright = _hoist_crane()
    try:
        upright.tick(10.0, 0.0, wall=0.0)
        for t in np.arange(10.0, 12.0, 0.1):
            upright.add_cells(float(t), *FULL, wall=0.0)
            upright.tick(float(t), 0.0, wall=0.0)
        assert abs(upright.model.tilt()) < math.radians(0.5) and not upright.notes
    finally:
        upright.close()


@pytest.mark.parametrize("moved", [0.0, 15.0])
def test_hoist_mode_asks_the_hooks_again_after_an_outage(moved: float) -> None:
    """A ladle taken over at 30 deg, then the PLC away for 6 s (longer than a weighing) while the
    crane tilted ``moved`` deg unheard: one ``JOIN_WINDOW`` after the load cells are back, the
    crane is taken over again where the hooks tell; a crane that did not move is left as it is."""
    def deg(t: float) -> float:
        return 30.0 if t < 17.0 else 30.0 + moved

    cells = _tilted_cells(deg, 150e3)
    crane = _hoist_crane()
    try:
        crane.tick(10.0, 0.0, wall=0.0)
        stamps = [t for t in np.arange(10.0, 22.0, 0.1) if not 14.0 < t < 20.0]
        for t in stamps:
            crane.add_cells(float(t), *cells(float(t)), wall=0.0)
            crane.tick(float(t), 0.0, wall=0.0)
            while crane.unanswered is not None and crane.model_time is not None:  # the answers, at once
                waiting = crane.unanswered
                crane.add_pour(waiting, 150e3, wall=0.0)
                crane.set_friction_terms(waiting, _terms(1.0), wall=0.0)
                if crane.unanswered == waiting:
                    break
        taken = [n for n in crane.notes if "taken over" in n]
        assert len(taken) == (2 if moved else 1), crane.notes
        assert crane.model_time is not None and crane.model_time > 21.5
        assert math.degrees(crane.model.tilt()) == pytest.approx(30.0 + moved, abs=0.3)
    finally:
        crane.close()
