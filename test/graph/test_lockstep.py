"""The --fast replay's lockstep as plain calls: what the graph will answer, and when it has."""

from __future__ import annotations

import math

import pytest

from ladle_twin_ros.core.charges import ChargeSpan
from ladle_twin_ros.graph.lockstep import Lockstep, Timing
from ladle_twin_ros.params import DEFAULTS
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    COMPARISON_TOPIC,
    HOIST_TOPIC,
    JOINT_STATES_TOPIC,
    POUR_TOPIC,
)

ANGLE = Timing(joint_state_period=0.1, crane_trail=0.3, flow_publish_period=0.5, weigh_window=5.0, mode="angle")
HOIST = Timing(0.1, 0.3, 0.5, 5.0, "hoist")
CHARGE = ChargeSpan(hooked=10.0, answers_from=15.0, end=60.0, setting_down=55.0)


def test_the_timing_is_the_nodes_own_parameters() -> None:
    timing = Timing.of(DEFAULTS)
    crane = DEFAULTS.crane_model_node
    assert timing.crane_trail == pytest.approx(crane.command_latency + crane.publish_period)
    assert timing.mode == DEFAULTS.flow_node.mode


def test_the_flow_answers_the_newest_tilt_once_the_load_cells_reached_it() -> None:
    lock = Lockstep(ANGLE, [CHARGE])
    for t in (20.0, 20.5):
        lock.sent(ANGLE_TOPIC, t, taken=True)
    lock.sent(CELLS_TOPIC, 20.2, taken=True)
    assert lock.flow_target(21.0) == 20.0  # the newest waits for the load cells
    lock.sent(CELLS_TOPIC, 20.6, taken=True)
    assert lock.flow_target(21.0) == 20.5


def test_samples_the_nodes_drop_are_not_waited_for() -> None:
    lock = Lockstep(ANGLE, [CHARGE])
    lock.sent(CELLS_TOPIC, 30.0, taken=True)
    lock.sent(ANGLE_TOPIC, 20.0, taken=True)
    lock.sent(ANGLE_TOPIC, 21.0, taken=False)  # NaN
    lock.sent(ANGLE_TOPIC, 19.0, taken=True)  # stamp going back
    lock.sent(ANGLE_TOPIC, 5.0, taken=True)  # before the hook
    assert lock.flow_target(22.0) == 20.0
    lock.sent(HOIST_TOPIC, 25.0, taken=False)
    assert lock.command_due is None


def test_caught_up_needs_the_crane_the_flow_and_the_comparator() -> None:
    lock = Lockstep(ANGLE, [CHARGE])
    for t in (20.0, 20.5, 21.0):
        lock.sent(CELLS_TOPIC, t, taken=True)
        lock.sent(ANGLE_TOPIC, t, taken=True)
    latest = {JOINT_STATES_TOPIC: 21.0 - 0.31}
    assert not lock.caught_up(latest, 21.0)  # the crane trails more than it does
    latest[JOINT_STATES_TOPIC] = 20.7
    assert not lock.caught_up(latest, 21.0)  # no flow output yet
    latest[POUR_TOPIC] = 21.0
    assert not lock.caught_up(latest, 21.0)  # the comparator has not answered the load cells to 21 s
    latest[COMPARISON_TOPIC] = 21.0
    assert lock.caught_up(latest, 21.0)


def test_while_the_charge_is_weighed_only_the_crane_is_waited_for() -> None:
    lock = Lockstep(ANGLE, [CHARGE])
    lock.sent(CELLS_TOPIC, 12.0, taken=True)
    assert not lock.weighing_over(15.5)  # weighed at 15 s: the flow answers from the slice after
    assert lock.caught_up({JOINT_STATES_TOPIC: 11.7}, 12.0)
    assert lock.weighing_over(16.5)


def test_in_hoist_mode_the_flow_follows_the_clock_until_the_set_down() -> None:
    lock = Lockstep(HOIST, [CHARGE])
    assert lock.flow_target(30.0) == pytest.approx(30.0 - 0.3 - 0.5)
    assert lock.weighing_over(30.0) and not lock.weighing_over(56.0)
    assert lock.caught_up({JOINT_STATES_TOPIC: 55.8}, 56.0)  # past the fall: no flow output waited for


def test_a_command_is_due_until_the_crane_stepped_to_it() -> None:
    lock = Lockstep(ANGLE, [CHARGE])
    lock.sent(HOIST_TOPIC, 20.0, taken=True)
    assert lock.command_due == 20.0
    assert not lock.crane_stepped({JOINT_STATES_TOPIC: 19.8}, 20.0)
    assert lock.crane_stepped({JOINT_STATES_TOPIC: 19.9}, 20.0)  # within one joint-state period
    lock.command_synced = 20.0
    assert lock.command_due is None


def test_after_a_restart_only_what_is_sent_from_then_is_waited_for() -> None:
    lock = Lockstep(ANGLE, [CHARGE])
    for t in (20.0, 21.0):
        lock.sent(CELLS_TOPIC, t, taken=True)
        lock.sent(ANGLE_TOPIC, t, taken=True)
    lock.forget()
    assert lock.flow_target(22.0) == -math.inf and lock.cells == []
    lock.sent(CELLS_TOPIC, 22.0, taken=True)
    lock.sent(ANGLE_TOPIC, 22.0, taken=True)
    assert lock.flow_target(23.0) == 22.0
