"""Which ladle a charge poured (core.ladles): the plant's ladle tracking matched to charges by
stamps alone, on closed-form days (helpers.days)."""

from __future__ import annotations

import itertools
import math

import pytest
from helpers.days import CAPACITY, EMPTY, hooks_only, pour

from ladle_twin_ros.core.charges import ChargeLimits, ChargeTracker
from ladle_twin_ros.core.ladles import UNKNOWN_LADLE, IdentityLog, LadleIdentity
from ladle_twin_ros.core.validation import InputError

L04, L07, L09 = LadleIdentity("L04", "H1"), LadleIdentity("L07", "H2"), LadleIdentity("L09")


def _log(*heard: tuple[float, LadleIdentity]) -> IdentityLog:
    log = IdentityLog()
    for t, identity in heard:
        log.add(t, identity)
    return log


def test_the_last_identity_up_to_the_weighing_wins() -> None:
    # a correction before the weighing (L04 then L07) is taken; one said after it is not
    log = _log((10.0, L04), (12.0, L07), (30.0, L09))
    assert log.pick(5.0, 15.0, 100.0) == L07


def test_without_one_before_the_weighing_the_first_during_the_charge() -> None:
    log = _log((40.0, L07), (70.0, L09), (200.0, L04))
    assert log.pick(5.0, 15.0, 100.0) == L07
    assert log.pick(5.0, 15.0, 35.0) == UNKNOWN_LADLE  # none before its end either


def test_an_identity_from_before_the_last_ladle_left_is_that_ladles() -> None:
    # a tracking that named only the first ladle of a shift names no other
    log = _log((0.0, L04), (30.0, L04))
    assert log.pick(-math.inf, 5.0, 60.0) == L04
    assert log.pick(60.0, 75.0, 130.0) == UNKNOWN_LADLE
    # said exactly when the last ladle left (the next one hooked at once): the next one's
    assert _log((60.0, L07)).pick(60.0, 65.0, 130.0) == L07


def test_arrival_order_does_not_matter() -> None:
    heard = [(10.0, L04), (12.0, L07), (14.0, L09), (40.0, L04)]
    picks = {_log(*order).pick(5.0, 13.0, 100.0) for order in itertools.permutations(heard)}
    assert picks == {L07}


def test_identities_without_a_ladle_or_a_finite_stamp_say_nothing() -> None:
    log = _log((10.0, LadleIdentity("", "H9")), (math.nan, L04), (11.0, UNKNOWN_LADLE))
    assert len(log) == 0 and log.pick(0.0, 20.0, 100.0) == UNKNOWN_LADLE


def test_only_the_newest_are_kept() -> None:
    log = IdentityLog(kept=3)
    for k in range(10):
        log.add(float(k), LadleIdentity(f"L{k}"))
    assert len(log) == 3 and log.pick(-math.inf, 100.0, math.inf) == LadleIdentity("L9")


def test_an_id_is_printable_and_of_a_bounded_length() -> None:
    assert LadleIdentity(" L04 ", "H1 ") == LadleIdentity("L04", "H1")
    for bad in ("L0\n4", "x" * 201, "L\x004"):
        with pytest.raises(InputError, match="printable"):
            LadleIdentity(bad)


@pytest.mark.parametrize("splice", [False, True])
def test_a_charge_knows_when_the_last_ladle_left_and_takes_its_own_identity(splice: bool) -> None:
    # two ladles, set down between them or spliced; the tracking says each ladle every 30 s
    day = pour(0.0, 330000.0) + ([] if splice else hooks_only(60.0, 20.0))
    second_at = 60.0 if splice else 80.0
    day += pour(second_at, 310000.0) + hooks_only(second_at + 60.0, 5.0)
    tracker = ChargeTracker(EMPTY, CAPACITY, ChargeLimits())
    for t, hm, tilt in day:
        tracker.add_tilt(t, tilt)
        tracker.add_cells(t, hm)
    first, second = tracker.charges
    assert first.previous_left_at == -math.inf
    assert second.previous_left_at == pytest.approx(60.0)  # set down, or the next ladle came
    heard = [(t, L04) for t in (0.0, 30.0)] + [(second_at + t, L07) for t in (0.0, 30.0)]
    for order in (heard, heard[::-1]):
        log = _log(*order)
        assert (log.of_charge(first), log.of_charge(second)) == (L04, L07)
