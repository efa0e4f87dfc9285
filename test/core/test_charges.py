"""The charge lifecycle (core.charges) on a crane's day made of closed-form streams: exchanges,
abrupt splices, a lift without a pour, a stream ending mid-pour, NaN and gaps."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers.days import CAPACITY, DT, EMPTY, hooks_only, pour

from ladle_twin_ros.core.charges import JOIN_WINDOW, ChargeLimits, ChargePhase, ChargeTracker
from ladle_twin_ros.core.validation import InputError


def _run(samples: list[tuple[float, float, float]], finish: bool = True) -> ChargeTracker:
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t, hm, tilt in samples:
        tracker.add_tilt(t, tilt)
        tracker.add_cells(t, hm)
    if finish:
        tracker.finish(samples[-1][0])
    return tracker


def test_a_day_of_exchanges() -> None:
    day = (hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 20.0)
           + pour(85.0, 310000.0) + hooks_only(145.0, 5.0))
    tracker = _run(day)
    assert [c.charge_id for c in tracker.charges] == [1, 2]
    first, second = tracker.charges
    assert first.initial_hm_mass == pytest.approx(330000.0) and second.initial_hm_mass == pytest.approx(310000.0)
    assert first.hooked_at == pytest.approx(5.0) and first.weighed_at == pytest.approx(5.0)
    assert first.pour_started_at is not None and 10.0 < first.pour_started_at - 5.0 < 12.0  # 2 % of the charge gone: 0.8 s into the pour
    assert first.ended_at == pytest.approx(65.0) and first.end_reason == "set down"
    assert not first.incomplete and not second.incomplete
    assert tracker.phase == ChargePhase.NO_LADLE and tracker.current is None


def test_abrupt_splice_from_an_empty_ladle_at_full_tilt_to_a_full_one_upright() -> None:
    # plc-sim --loop: the first charge ends at 100 deg, the next sample is the next full ladle
    day = pour(0.0, 330000.0, back_to=math.radians(100.0)) + pour(60.0, 320000.0)
    tracker = _run(day)
    assert [(c.charge_id, c.end_reason) for c in tracker.charges] == [(1, "a new ladle came"), (2, "the stream ended")]
    assert tracker.charges[1].initial_hm_mass == pytest.approx(320000.0)
    assert not tracker.charges[0].incomplete
    assert not tracker.charges[1].incomplete  # back upright when the stream ended


def test_a_lift_without_a_pour_is_no_charge() -> None:
    full_then_down = [(t, 330000.0, 0.0) for t in np.arange(5.0, 25.0, DT)]
    day = hooks_only(0.0, 5.0) + full_then_down + hooks_only(25.0, 5.0) + pour(30.0, 300000.0)
    tracker = _run(day)
    assert [c.charge_id for c in tracker.charges] == [1]
    assert tracker.charges[0].initial_hm_mass == pytest.approx(300000.0)


def test_a_stream_ending_mid_pour_leaves_an_incomplete_charge() -> None:
    day = pour(0.0, 330000.0)[:250]  # 10 s upright + 15 s of the pour
    tracker = _run(day, finish=False)
    assert tracker.phase == ChargePhase.POURING and tracker.charge_id == 1
    (charge,) = tracker.finish(day[-1][0])
    assert charge.incomplete and charge.end_reason == "the stream ended"


def test_nan_and_gaps_in_the_load_cells() -> None:
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 5.0)
    noisy = [(t, math.nan if k % 7 == 3 else hm, tilt) for k, (t, hm, tilt) in enumerate(day)]
    gap = [s for s in noisy if not 30.0 < s[0] < 45.0]  # 15 s without load cells mid-pour
    tracker = _run(gap)
    (charge,) = tracker.charges
    assert charge.initial_hm_mass == pytest.approx(330000.0) and not charge.incomplete
    assert charge.input_gap == pytest.approx(15.0, abs=0.2) and charge.inputs_missing(ChargeLimits())
    assert not ChargeTracker(EMPTY, CAPACITY).charges and not _run(day).charges[0].inputs_missing(ChargeLimits())


def test_weighing_needs_upright_and_plausible() -> None:
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for k, t in enumerate(np.arange(0.0, 30.0, DT)):  # a swinging ladle: the median, as the flow weighs
        tracker.add_tilt(t, 0.0)
        tracker.add_cells(t, 330000.0 + (5000.0 if k % 2 else -5000.0))
    assert tracker.phase == ChargePhase.WEIGHED and tracker.current is not None
    assert tracker.current.initial_hm_mass == pytest.approx(330000.0, abs=5000.0)
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t in np.arange(0.0, 30.0, DT):  # steady but tilted: no upright weighing, weighed where it stands
        tracker.add_tilt(t, math.radians(20.0))
        tracker.add_cells(t, 330000.0)
    assert tracker.phase == ChargePhase.POURING and tracker.current is not None and tracker.current.joined
    assert tracker.current.initial_hm_mass == pytest.approx(330000.0)
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t in np.arange(0.0, 30.0, DT):  # more than the ladle holds: another crane's cells
        tracker.add_tilt(t, 0.0)
        tracker.add_cells(t, 2 * CAPACITY)
    assert tracker.phase == ChargePhase.HOOKED and tracker.finish(30.0) == []
    with pytest.raises(InputError, match="ladle_present"):
        ChargeLimits(ladle_present=1.5)


def test_resumed_mid_pour_goes_on_with_the_same_charge() -> None:
    day = pour(0.0, 330000.0) + hooks_only(60.0, 5.0) + pour(65.0, 300000.0)
    through = _run(day)
    cut = 200  # 20 s in: pouring
    first = _run(day[:cut], finish=False)
    assert first.phase == ChargePhase.POURING and first.current is not None
    resumed = ChargeTracker(EMPTY, CAPACITY)
    resumed.resume(first.current, held_hm=day[cut - 1][1])
    for t, hm, tilt in day[cut:]:
        resumed.add_tilt(t, tilt)
        resumed.add_cells(t, hm)
    resumed.finish(day[-1][0])
    assert [(c.charge_id, c.initial_hm_mass, c.ended_at) for c in resumed.charges] == \
        [(c.charge_id, c.initial_hm_mass, c.ended_at) for c in through.charges]


def test_no_tilt_heard_yet_counts_as_upright() -> None:
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t in np.arange(0.0, 6.0, DT):  # load cells only, the angle stream not heard yet
        tracker.add_cells(t, 330000.0)
    assert tracker.phase == ChargePhase.WEIGHED


def test_weighing_takes_the_tilt_at_each_load_cell_stamp_not_the_newest_heard() -> None:
    """A node may take a backlog of tilts before the load cells of the same seconds: the ladle
    was upright when those cells weighed it, though the newest tilt is well into the pour."""
    day = pour(0.0, 330000.0)
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t, _, tilt in day[:200]:  # 20 s of tilts first (up to 25 deg)
        tracker.add_tilt(t, tilt)
    for t, hm, _ in day[:200]:
        tracker.add_cells(t, hm)
    assert tracker.current is not None and tracker.current.initial_hm_mass == pytest.approx(330000.0)


def test_a_ladle_being_lifted_onto_the_hooks_is_weighed_once_steady() -> None:
    # the load cells take the ladle's weight over 4 s (hooks only -> full): that window is no weighing
    ramp = [(5.0 + t, -EMPTY + (330000.0 + EMPTY) * t / 4.0, 0.0) for t in np.arange(0.0, 4.0, DT)]
    day = hooks_only(0.0, 5.0) + ramp + pour(9.0, 330000.0) + hooks_only(69.0, 5.0)
    tracker = _run(day)
    (charge,) = tracker.charges
    assert charge.initial_hm_mass == pytest.approx(330000.0)
    assert charge.hooked_at < 6.0 and charge.weighed_at is not None and charge.weighed_at > 9.0
    limits = ChargeLimits()
    with_ramp = ChargeTracker(EMPTY, CAPACITY, dataclasses.replace(limits, weigh_spread=10.0))
    for t, hm, tilt in day:  # a band no ramp exceeds: the ramp's median would be taken for the charge
        with_ramp.add_tilt(t, tilt)
        with_ramp.add_cells(t, hm)
    ramp_charge = with_ramp.charges[0] if with_ramp.charges else None
    assert ramp_charge is not None and ramp_charge.initial_hm_mass is not None
    assert ramp_charge.initial_hm_mass < 300000.0


def test_the_set_downs_fall_is_seen_before_the_hooks_are_empty() -> None:
    # returned upright with 2 t left, then the ladle's weight leaves the hooks over 4 s: its samples
    # weigh no hot metal (the HM they give falls to -EMPTY), from the first that fell past 2 % of
    # the charge below what the pour left
    left = 2000.0
    poured = [(t, max(hm, left), tilt) for t, hm, tilt in pour(5.0, 330000.0)]
    fall = [(65.0 + t, left - (left + EMPTY) * t / 4.0, 0.0) for t in np.arange(0.0, 4.0, DT)]
    tracker = _run(hooks_only(0.0, 5.0) + poured + fall + hooks_only(69.0, 5.0))
    (charge,) = tracker.charges
    first_past = next(t for t, hm, _ in fall if hm < left - 0.02 * 330000.0)
    assert charge.setting_down_at == pytest.approx(first_past)
    assert charge.ended_at is not None and charge.setting_down_at is not None
    assert charge.setting_down_at < charge.ended_at
    span = charge.span(5.0)
    assert span.holds(64.9) and not span.holds(first_past) and span.end == charge.ended_at
    # upright with its hot metal swaying (±1.5 t) is no set-down
    sway = [(65.0 + t, left + 1500.0 * math.sin(2.0 * t), 0.0) for t in np.arange(0.0, 30.0, DT)]
    still = _run(hooks_only(0.0, 5.0) + poured + sway, finish=False)
    assert still.phase == ChargePhase.RETURNED and still.current is not None
    assert still.current.setting_down_at is None


@pytest.mark.parametrize("poured", [0.1, 0.5, 0.9])
def test_a_ladle_first_seen_pouring_is_weighed_where_it_stands(poured: float) -> None:
    """The twin joins at 10/50/90 % of a pour (started, or its inputs back, mid-charge): the
    ladle is tilted before any upright weighing, so its HM left is the median of JOIN_WINDOW s of
    load cells, at the window's middle stamp (the hooks carry the whole weight at any tilt); the
    charge is flagged joined and ends as usual."""
    day = pour(0.0, 330000.0) + hooks_only(60.0, 5.0)
    join = 10.0 + 40.0 * poured
    tracker = _run([s for s in day if s[0] >= join - 1e-9])
    (charge,) = tracker.charges
    assert charge.joined and charge.weighed_at is not None and charge.initial_hm_mass is not None
    assert charge.weighed_at == pytest.approx(join + JOIN_WINDOW / 2, abs=1.5 * DT)
    left = 330000.0 * (1.0 - (charge.weighed_at - 10.0) / 40.0)
    assert charge.initial_hm_mass == pytest.approx(left, abs=0.001 * 330000.0)
    assert charge.pour_started_at == charge.weighed_at and charge.end_reason == "set down"


def test_a_joined_charge_then_the_next_ladle_weighed_upright_as_usual() -> None:
    """plc-sim --loop joined at 50 %: the joined charge ends at the jump to the next full ladle,
    which is weighed upright, unflagged (nothing of the first carries over)."""
    day = pour(0.0, 330000.0, back_to=math.radians(100.0))
    tracker = _run([s for s in day if s[0] >= 30.0] + pour(60.0, 320000.0))
    first, second = tracker.charges
    assert first.joined and first.end_reason == "a new ladle came"
    assert not second.joined and second.initial_hm_mass == pytest.approx(320000.0)
    assert second.weighed_at == pytest.approx(60.0)


def test_a_weighing_cut_short_by_the_tilt_is_weighed_where_it_stands() -> None:
    """An outage in the weighing window: the load cells stop 2 s after the hook and come back
    once the ladle tilts; the ladle is weighed where it stands then, flagged."""
    day = pour(0.0, 330000.0)
    tracker = _run([s for s in day if s[0] < 2.0 or s[0] >= 20.0])
    (charge,) = tracker.charges
    assert charge.joined and charge.weighed_at is not None and charge.weighed_at > 20.0
    assert charge.initial_hm_mass == pytest.approx(330000.0 * (1 - (charge.weighed_at - 10.0) / 40.0), rel=1e-3)


@pytest.mark.parametrize("tilt_first", [True, False])
@pytest.mark.parametrize("tilt_ahead", [0.0, 3.0])
@pytest.mark.parametrize("back_at, joined", [(7.0, False), (27.0, True)])
def test_after_an_outage_longer_than_the_weighing_window_only_a_new_tilt_tells(
        back_at: float, joined: bool, tilt_ahead: float, tilt_first: bool) -> None:
    """Both streams away from 1 s (the ladle upright, being weighed) for longer than the 5 s
    weighing window, the tilt read every 2 s: the load cells before the outage and the tilt heard
    before it say nothing of the ladle after it. Back at 7 s the ladle is still upright (until
    20 s): weighed afresh, not joined; back at 27 s it had tilted and begun to pour: weighed where
    it stands, flagged, whichever stream comes first, also when the tilt came back ``tilt_ahead``
    s before the load cells (the stale upright tilt weighed it whole)."""
    upright = [(0.1 * k, 330000.0, 0.0) for k in range(100)]
    day = [s for s in upright + pour(10.0, 330000.0) + hooks_only(70.0, 5.0)
           if s[0] < 1.0 or s[0] >= back_at - tilt_ahead - 1e-9]
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t, hm, tilt in day:
        video = round(t * 10) % 20 == 0
        if video and tilt_first:
            tracker.add_tilt(t, tilt)
        if t < 1.0 or t >= back_at - 1e-9:
            tracker.add_cells(t, hm)
        if video and not tilt_first:
            tracker.add_tilt(t, tilt)
    (charge,) = tracker.charges
    assert charge.joined is joined and charge.weighed_at is not None and charge.weighed_at >= back_at
    assert not charge.incomplete
    if joined:  # the median of 1 s of the falling load cells from the first tilt heard since
        assert charge.initial_hm_mass == pytest.approx(330000.0 * (1 - (charge.weighed_at - 20.0) / 40.0),
                                                       rel=1e-3)
    else:
        assert charge.initial_hm_mass == pytest.approx(330000.0)


def test_a_join_weighs_the_same_whichever_stream_comes_first() -> None:
    """Joined at 50 %: the tilt every 2 s (video), the load cells at 10 Hz, fed in stamp order or
    each second's load cells before that second's tilt (a player's slice): the same weighing."""
    day = [s for s in pour(0.0, 330000.0) + hooks_only(60.0, 5.0) if s[0] >= 30.0 - 1e-9]

    def video(t: float) -> bool:
        return round(t * 10) % 20 == 0

    ordered, sliced = ChargeTracker(EMPTY, CAPACITY), ChargeTracker(EMPTY, CAPACITY)
    for t, hm, tilt in day:
        if video(t):
            ordered.add_tilt(t, tilt)
        ordered.add_cells(t, hm)
    for second in range(30, 66):
        part = [s for s in day if second <= s[0] < second + 1]
        for t, hm, _ in part:
            sliced.add_cells(t, hm)
        for t, _, tilt in part:
            if video(t):  # after the load cells
                sliced.add_tilt(t, tilt)
    (a,), (b,) = ordered.charges, sliced.charges
    assert a.joined and b.joined
    assert b.weighed_at == pytest.approx(a.weighed_at, abs=1e-9)
    assert b.initial_hm_mass == pytest.approx(a.initial_hm_mass, rel=1e-9)


def test_stamps_going_back_are_no_outage() -> None:
    """Load cells whose stamps fall back into the first second between whole seconds (a PLC whose
    seconds field is stuck at 0, as the fuzz bag `stamps_zero` has it): no gap of their newest
    stamp is longer than the weighing window, so the ladle is weighed upright as it is."""
    upright = [(0.1 * k, 330000.0, 0.0) for k in range(100)]
    tracker = ChargeTracker(EMPTY, CAPACITY)
    for t, hm, tilt in upright + pour(10.0, 330000.0) + hooks_only(70.0, 5.0):
        whole = abs(t - round(t)) < 1e-9
        if whole and round(t) % 2 == 0:
            tracker.add_tilt(t, tilt)
        tracker.add_cells(t if whole else t % 1.0, hm)
    (charge,) = tracker.charges
    assert not charge.joined and charge.initial_hm_mass == pytest.approx(330000.0)
