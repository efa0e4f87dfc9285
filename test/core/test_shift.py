"""The shift log (core.shift): one summary per finished charge, as the comparator node keeps it,
on closed-form days driven the way the nodes are (the flow's tracker numbers the charges, a
twin 1 % off the measurements, the comparator's running means)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import pytest
from helpers.days import CAPACITY, EMPTY, Day, hooks_only, pour

from ladle_twin_ros.core.charges import ChargeLimits, ChargePhase, ChargeTracker
from ladle_twin_ros.core.comparison import WeightComparator
from ladle_twin_ros.core.ladles import LadleIdentity
from ladle_twin_ros.core.shift import TWIN_IDLE, ChargeSamples, ChargeSummary, ShiftLog
from ladle_twin_ros.core.validation import InputError

TWIN_BIAS = 0.01  # the twin holds 1 % more HM than the load cells weigh


class _Fit:
    """A fit that remembers what it was given."""

    def __init__(self, c: float = 0.42, fails: bool = False) -> None:
        self.c, self.fails = c, fails
        self.given: list[ChargeSamples] = []

    def __call__(self, samples: ChargeSamples) -> float:
        self.given.append(samples)
        if self.fails:
            raise InputError("the measured HM mass never falls: no pour in this record")
        return self.c


def _drive(day: Day, fit: _Fit | None = None, finish: bool = True, restart_at: float | None = None,
           deferred: bool = False, silent: tuple[int, ...] = (),
           identities: tuple[tuple[float, LadleIdentity], ...] = ()) -> tuple[ShiftLog, list[ChargeSummary],
                                                                               dict[int, float]]:
    """Feed a day as the nodes do; returns the log, its summaries and each charge's last mean
    error as the comparator published it. ``deferred``: the log does not fit (the node does);
    ``silent``: charges the twin gives nothing of; ``identities``: the ladle tracking's, each
    given with the first load cell sample at or after its stamp."""
    log = ShiftLog(EMPTY, CAPACITY, ChargeLimits(), None if deferred else fit or _Fit())
    flow = ChargeTracker(EMPTY, CAPACITY)  # the flow node's numbering of the charges
    comparator: WeightComparator | None = None
    summaries: list[ChargeSummary] = []
    means: dict[int, float] = {}
    said = sorted(identities, key=lambda ti: ti[0])
    for t, hm, tilt in day:
        while said and said[0][0] <= t:
            log.add_identity(*said.pop(0))
        if restart_at is not None and t >= restart_at:
            log.mark_restarted()
            restart_at = None
        flow.add_tilt(t, tilt)
        flow.add_cells(t, hm)
        on_hooks, due = log.add_cells(t, hm)
        summaries += due
        charge = flow.current
        if charge is None or charge.initial_hm_mass is None or charge.charge_id in silent:
            continue
        simulated = max(hm, 0.0) * (1.0 + TWIN_BIAS)
        new, due = log.add_pour(t, charge.charge_id, tilt, charge.initial_hm_mass,
                                charge.initial_hm_mass - simulated, 0.3)
        summaries += due
        if new:
            comparator = WeightComparator(charge.initial_hm_mass, EMPTY)
        assert comparator is not None
        if on_hooks:
            sample = comparator.update(hm, simulated)
            summaries += log.add_comparison(t, sample)
            means[charge.charge_id] = sample.mean_error_percent
    if finish:
        summaries += log.finish(day[-1][0])
    return log, summaries, means


def test_a_day_of_exchanges_gives_a_summary_per_charge() -> None:
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 20.0) + pour(85.0, 310000.0)
    day += hooks_only(145.0, 10.0)
    fit = _Fit()
    log, summaries, means = _drive(day, fit)
    first, second = summaries
    assert (first.charge_id, second.charge_id) == (1, 2)
    assert (first.end_reason, second.end_reason) == ("set down", "set down")
    assert first.start == pytest.approx(5.0) and first.end == pytest.approx(65.0)
    assert 15.0 < first.pour_start < 17.0  # 2 % of the charge gone, 0.8 s into the pour
    assert first.initial_hm_mass == pytest.approx(330000.0) and second.initial_hm_mass == pytest.approx(310000.0)
    assert first.poured_hm_mass == pytest.approx(330000.0)  # poured out
    assert first.mean_error_percent == pytest.approx(means[1]) and second.mean_error_percent == means[2]
    assert 0.0 < first.mean_error_percent < 1.0 and first.mean_error_percent_first75 > 0.0
    assert first.c == 0.3 and first.optimum_c == 0.42 and not first.fit_failure
    assert not (first.incomplete or first.inputs_missing or first.restarted)
    assert log.finished == 2 and log.phase == ChargePhase.NO_LADLE
    # the fit got each charge's own samples: from its hook to its end
    assert [s.cells_time[0] for s in fit.given] == pytest.approx([5.0, 85.0])
    assert [s.initial_hm_mass for s in fit.given] == [330000.0, 310000.0]
    assert all(s.cells_time[-1] < 65.0 for s in fit.given[:1])


def test_a_summary_the_caller_fits_holds_its_own_samples() -> None:
    """As the comparator node does it (the fit on a thread of its own): without a fit the log
    gives each summary with a copy of its charge's samples; ``fitted`` fills in the optimum."""
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 20.0) + pour(85.0, 310000.0)
    _, summaries, _ = _drive(day + hooks_only(145.0, 10.0), deferred=True)
    first, second = summaries
    assert math.isnan(first.optimum_c) and not first.fit_failure and first.samples is not None
    assert first.samples.cells_time[0] == pytest.approx(5.0) and first.samples.cells_time[-1] < 65.0
    assert second.samples is not None and second.samples.initial_hm_mass == 310000.0
    fit = _Fit(0.37)
    done = first.fitted(fit)
    assert fit.given == [first.samples] and done.samples is None
    assert done == replace(first, optimum_c=0.37)  # the samples are no part of a summary's value
    failed = second.fitted(_Fit(fails=True))
    assert math.isnan(failed.optimum_c) and "never falls" in failed.fit_failure


def test_a_summary_goes_out_once_the_twin_compared_the_charge() -> None:
    """With the twin in step the summary goes out at the set-down; with the twin 20 s of stamps
    behind (a loaded machine) once its last comparison came, not before; with the twin silent
    after t = 40 s (its flow node down), once it was idle for ``TWIN_IDLE`` s past the end,
    saying so."""
    day = pour(0.0, 330000.0) + hooks_only(60.0, 15.0)
    at_set_down = _drive(day[:601], finish=False)[1]  # 600 samples of the ladle, then the hooks
    assert [s.end for s in at_set_down] == pytest.approx([60.0])
    _, waiting, _ = _lagged(day, lambda t: 20.0, finish=False)
    assert waiting == []  # 15 s of hooks after the set down: the twin's outputs until 60 s not all in
    _, (late,), _ = _lagged(day + hooks_only(75.0, 5.0), lambda t: 20.0, finish=False)
    assert late.mean_error_percent == pytest.approx(at_set_down[0].mean_error_percent)
    assert late.sample_count == at_set_down[0].sample_count and late.end_reason == "set down"
    long_day = pour(0.0, 330000.0) + hooks_only(60.0, TWIN_IDLE + 1.0)
    _, waiting, _ = _lagged(long_day[:-12], lambda t: 0.0, answer_until=40.0, finish=False)
    assert waiting == []
    _, (silent,), _ = _lagged(long_day, lambda t: 0.0, answer_until=40.0, finish=False)
    assert silent.end_reason.startswith("set down; the twin's outputs of it stopped (compared to t = 40.0 s")
    assert silent.sample_count < late.sample_count


def test_a_twin_slower_than_the_load_cells_is_waited_for_until_it_is_idle() -> None:
    """Tilts (and so the twin's outputs) every 0.7 s (a deadband), load cells ten times a second:
    the last weighed samples after the twin's last output before the set-down (59.5 s) are never
    compared; the summary goes out once the twin sent nothing for ``TWIN_IDLE`` s past the end,
    with nothing to flag (the uncompared stretch is shorter than a gap)."""
    day = pour(0.0, 330000.0) + hooks_only(60.0, TWIN_IDLE + 1.0)
    _, waiting, _ = _lagged(day[:-12], lambda t: 0.0, every=7, finish=False)
    assert waiting == []
    _, (summary,), _ = _lagged(day, lambda t: 0.0, every=7, finish=False)
    assert summary.end_reason == "set down" and summary.end == pytest.approx(60.0)
    # the stream stops before that (a replay's end): due once the caller says nothing comes
    log, waiting, _ = _lagged(day[:-12], lambda t: 0.0, every=7, finish=False)
    (stopped,) = log.inputs_stopped()
    assert stopped == summary and log.inputs_stopped() == []
    assert summary.sample_count == 596 - 109  # stamps 10.9 s (2 % poured) to 59.5 s


def test_abrupt_splice_and_a_stream_ending_mid_pour() -> None:
    # plc-sim --loop: an empty ladle at 100 deg, the next sample a full one upright; the bag ends mid-pour
    day = pour(0.0, 330000.0, back_to=math.radians(100.0)) + pour(60.0, 320000.0)[:250]
    _, summaries, _ = _drive(day)
    first, second = summaries
    assert first.end_reason == "a new ladle came" and first.end == pytest.approx(60.0)
    assert not first.incomplete
    assert second.end_reason == "the stream ended" and second.incomplete
    assert second.poured_hm_mass < 0.5 * 320000.0


def test_a_lift_without_a_pour_and_a_failed_fit() -> None:
    lifted = [(5.0 + 0.1 * k, 330000.0, 0.0) for k in range(200)]  # weighed, set down unpoured
    day = hooks_only(0.0, 5.0) + lifted + hooks_only(25.0, 5.0) + pour(30.0, 300000.0) + hooks_only(90.0, 5.0)
    _, summaries, _ = _drive(day, _Fit(fails=True))
    (only,) = summaries  # the lift is no charge; the flow gave its number to the next ladle
    assert only.charge_id == 1 and only.initial_hm_mass == pytest.approx(300000.0)
    assert math.isnan(only.optimum_c) and "never falls" in only.fit_failure


def test_gaps_nan_free_and_a_restart_are_flagged() -> None:
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 10.0)
    gap = [s for s in day if not 30.0 < s[0] < 45.0]  # 15 s without load cells mid-pour
    _, summaries, _ = _drive(gap + pour(75.0, 300000.0) + hooks_only(135.0, 10.0), restart_at=40.0)
    first, second = summaries
    assert first.longest_input_gap == pytest.approx(15.0, abs=0.2) and first.inputs_missing
    assert first.restarted  # the node restarted during the charge
    assert not (second.inputs_missing or second.restarted)
    assert second.longest_input_gap == pytest.approx(0.1, abs=0.01)


def test_the_set_downs_fall_is_compared_with_nothing() -> None:
    """The ladle's weight leaving the hooks (upright, returned) weighs no hot metal: from the first
    sample that fell past 2 % of the charge below what the pour left it is not compared, and the
    summary's means are the pour's (the twin's 1 % bias; the fall would add errors up to 100 %)."""
    left = 2000.0
    poured = [(t, max(hm, left), tilt) for t, hm, tilt in pour(5.0, 330000.0)]
    fall = [(65.0 + 0.1 * k, left - (left + EMPTY) * k / 40.0, 0.0) for k in range(40)]
    day = hooks_only(0.0, 5.0) + poured + fall + hooks_only(69.0, 10.0)
    _, (summary,), means = _drive(day)
    first_past = next(k for k, (_, hm, _) in enumerate(fall) if hm < left - 0.02 * 330000.0)
    started = next(k for k, (_, hm, _) in enumerate(poured) if hm < 0.98 * 330000.0)
    assert summary.end_reason == "set down" and summary.end > fall[first_past][0]  # ends when the hooks are free
    assert summary.sample_count == len(poured) - started + first_past
    assert summary.mean_error_percent == pytest.approx(means[1]) and summary.mean_error_percent < 1.0


def _lagged(day: Day, lag: Callable[[float], float], answer_until: float = math.inf, every: int = 1,
            finish: bool = True) -> tuple[ShiftLog, list[ChargeSummary], int]:
    """Feed a day with the twin's pour state of stamp t (and the comparisons it makes) reaching
    the log ``lag(t)`` s of stamps behind the load cells, as on a loaded machine; the twin answers
    nothing stamped after ``answer_until`` (its flow node down), and only at every ``every``-th
    sample (a slower tilt). Returns the log, its summaries and the pour states it told as over."""
    log = ShiftLog(EMPTY, CAPACITY, ChargeLimits(), _Fit())
    flow = ChargeTracker(EMPTY, CAPACITY)
    pours: list[tuple[float, int, float, float, float]] = []  # as the flow published them
    cells: list[tuple[float, float]] = []  # weighing HM, waiting for the twin to cover them
    summaries: list[ChargeSummary] = []
    comparators: dict[int, WeightComparator] = {}
    late = 0
    for k, (t, hm, tilt) in enumerate(day):
        flow.add_tilt(t, tilt)
        flow.add_cells(t, hm)
        on_hooks, due = log.add_cells(t, hm)
        summaries += due
        if on_hooks:
            cells.append((t, hm))
        charge = flow.current
        if charge is not None and charge.initial_hm_mass is not None and t <= answer_until and k % every == 0:
            pours.append((t, charge.charge_id, tilt, charge.initial_hm_mass, max(hm, 0.0) * (1.0 + TWIN_BIAS)))
        while pours and pours[0][0] + lag(pours[0][0]) <= t:  # what reaches the comparator by now
            stamp, cid, th, m0, simulated = pours.pop(0)
            if log.is_over(stamp, cid, m0):
                late += 1
                summaries += log.passed(stamp, cid, m0)
                continue
            summaries += log.add_pour(stamp, cid, th, m0, m0 - simulated, 0.3)[1]
            comparator = comparators.setdefault(cid, WeightComparator(m0, EMPTY))
            while cells and cells[0][0] <= stamp:  # the load cells the twin covers now
                cell_t, measured = cells.pop(0)
                summaries += log.add_comparison(cell_t, comparator.update(measured, measured * (1.0 + TWIN_BIAS)))
    if finish:
        summaries += log.finish(day[-1][0])
    return log, summaries, late


def test_the_twin_trailing_by_seconds_gives_each_charge_once_and_whole() -> None:
    """The twin's pour states trail the load cells by 8 s of stamps (a loaded machine, a replay by
    the wall clock), across a splice whose last ladle stands at full tilt: one summary per charge,
    each as with the twin in step; the first charge's late states are refused as over, not taken
    for a new charge restarting its means."""
    day = pour(0.0, 330000.0, back_to=math.radians(100.0)) + pour(60.0, 320000.0) + hooks_only(120.0, 10.0)
    _, in_step, late_in_step = _lagged(day, lambda t: 0.0)
    log, summaries, late = _lagged(day, lambda t: 8.0)
    assert [(s.charge_id, s.end_reason) for s in summaries] == [(1, "a new ladle came"), (2, "set down")]
    assert late_in_step == late == 0  # every state of the first charge waited for
    assert log.is_over(59.0, 1, 330000.0) and log.is_over(61.0, 1, 330000.0)
    assert not log.is_over(59.0, 1, 310000.0)  # the same number after a lift: another weighing
    # the new ladle's pour is compared as such (not as returned from the last one's full tilt),
    # and each charge's summary waited for all its comparisons
    for got, want in zip(summaries, in_step, strict=True):
        assert got.poured_hm_mass == want.poured_hm_mass and got.sample_count == want.sample_count
        assert got.mean_error_percent == pytest.approx(want.mean_error_percent)


@pytest.mark.parametrize("set_down", [True, False])
def test_a_charge_the_twin_gave_nothing_of_ends_incomplete_and_the_next_is_clean(set_down: bool) -> None:
    """The ladle poured while the twin was silent (hoist mode joining mid-pour, the flow node
    down): a summary all the same, incomplete and why, nothing made up; the next charge's means
    are its own, whether it is set down or the stream ends with it on the hooks."""
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 20.0) + pour(85.0, 310000.0)
    _, summaries, means = _drive(day + (hooks_only(145.0, 10.0) if set_down else []), silent=(1,))
    first, second = summaries
    assert first.charge_id == 1 and first.incomplete and "not followed: the twin gave no output" in first.end_reason
    assert first.initial_hm_mass == pytest.approx(330000.0) and 15.0 < first.pour_start < 17.0
    assert all(math.isnan(v) for v in (first.poured_hm_mass, first.mean_error_percent, first.c,
                                       first.optimum_c)) and first.sample_count == 0
    assert second.charge_id == 2 and not second.incomplete and second.mean_error_percent == means[2]
    assert 0.0 < second.mean_error_percent < 1.0 and 1 not in means


@pytest.mark.parametrize("ahead", [0.0, 2.0])
def test_a_charge_begins_at_its_hook_whichever_stream_comes_first(ahead: float) -> None:
    """A charge joined mid-pour (the recording begins at 25 s), the twin's pour states reaching
    the log ``ahead`` s of stamps before the load cells of the same time (the streams come in no
    set order): the summary is the same, the charge beginning at its hook (the first load cells),
    not at the twin's first output (its weighing, a second later)."""
    day = [s for s in hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 10.0) if s[0] >= 25.0]
    flow = ChargeTracker(EMPTY, CAPACITY)
    pours = []
    for t, hm, tilt in day:
        flow.add_tilt(t, tilt)
        flow.add_cells(t, hm)
        charge = flow.current
        if charge is not None and charge.initial_hm_mass is not None:
            pours.append((t, charge.charge_id, tilt, charge.initial_hm_mass, max(hm, 0.0) * (1.0 + TWIN_BIAS),
                          charge.joined))
    log = ShiftLog(EMPTY, CAPACITY, ChargeLimits(), _Fit())
    summaries: list[ChargeSummary] = []
    comparator = None
    for t, hm, _ in day:
        while pours and pours[0][0] <= t + ahead:
            stamp, cid, tilt, m0, simulated, joined = pours.pop(0)
            new, due = log.add_pour(stamp, cid, tilt, m0, m0 - simulated, 0.3, joined=joined)
            summaries += due
            comparator = WeightComparator(m0, EMPTY) if new else comparator
        on_hooks, due = log.add_cells(t, hm)
        summaries += due
        if on_hooks and log.comparing and comparator is not None:
            summaries += log.add_comparison(t, comparator.update(hm, max(hm, 0.0) * (1.0 + TWIN_BIAS)))
    summaries += log.finish(day[-1][0])
    (summary,) = summaries
    assert summary.start == pytest.approx(25.0) and summary.end == pytest.approx(65.0)
    assert summary.joined and not summary.incomplete


def test_the_poured_mass_is_the_twins_at_the_last_load_cells_compared() -> None:
    """The twin drains on past the ladle's last load cell sample (its states run to the next hook,
    a stream's end): its poured mass there is compared with nothing, so the summary gives the
    poured mass at the last sample compared, as the offline replay does."""
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0)
    log, _, _ = _drive(day, finish=False)
    charge = log.open
    assert charge is not None and charge.last is not None
    at_last = charge.initial - charge.last.simulated_hm
    t, _, tilt = day[-1]
    log.add_pour(t + 0.5, charge.charge_id, tilt, charge.initial, at_last + 5000.0, 0.3)
    (summary,) = log.finish(t)
    assert summary.poured_hm_mass == pytest.approx(at_last, rel=1e-12)


@pytest.mark.parametrize("silent", [(), (2,)])
def test_each_summary_names_its_own_ladle(silent: tuple[int, ...]) -> None:
    """The tracking names the first ladle every 30 s and the second once, late (10 s after its
    hook); the third ladle is named by nobody. A charge the twin gave nothing of is named too."""
    day = hooks_only(0.0, 5.0) + pour(5.0, 330000.0) + hooks_only(65.0, 20.0) + pour(85.0, 310000.0)
    day += hooks_only(145.0, 10.0) + pour(155.0, 300000.0) + hooks_only(215.0, 5.0)
    said = ((5.0, LadleIdentity("L04", "H1")), (35.0, LadleIdentity("L04", "H1")),
            (95.0, LadleIdentity("L07", "H2")))
    _, summaries, _ = _drive(day, silent=silent, identities=said)
    assert [(s.ladle_id, s.heat_id) for s in summaries] == [("L04", "H1"), ("L07", "H2"), ("", "")]
    assert summaries[1].incomplete == bool(silent)
