"""The crane's shift as the comparator sees it: one summary per finished charge (twin/charges).

:class:`ShiftLog` follows the twin's charges (``PourState.charge_id``: the flow node's
:class:`~ladle_twin_ros.core.charges.ChargeTracker`) and the ladle on the hooks (a tracker of its
own over the same load cells and the twin's tilt, with the same thresholds). A charge is over
when its ladle left the hooks (set down) or the next ladle came; its summary waits until the
comparator compared its last weighed load cell sample, the twin went past its end
(:meth:`ShiftLog.passed`) or began its next charge, or sent nothing of it for ``twin_idle`` s of
load cell stamps after its end, or nothing came at all (:meth:`ShiftLog.inputs_stopped`, the
caller's wall clock: a replay's end): the twin's outputs still on their way for it (the flow trails
the measurements, by seconds of stamps on a loaded machine or a replay by the wall clock) are in,
however late. The twin's outputs after that are refused as over (:meth:`ShiftLog.is_over`), not
taken for a new charge. A twin that stopped more than ``max_gap`` before the last weighed
sample gets the summary of what was compared, its end reason saying so. The
summary holds the weighed and poured
HM, the comparator's means (Table 3), the c poured with, the c that fits the charge best (an
angle-driven fit over the charge's tilts and load cells: injected, or left to the caller,
:meth:`ChargeSummary.fitted`) and flags. A charge whose measured HM never fell (a ladle
lifted and set down) has no summary, as it is no charge. A ladle weighed that poured while the
twin gave nothing of it (the flow node down) has one all the same:
incomplete, "not followed" and why in its end reason, its twin values NaN, never made up.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from ladle_twin_ros.core.charges import NEW_LADLE, Charge, ChargeLimits, ChargePhase, ChargeTracker
from ladle_twin_ros.core.comparison import ComparisonSample
from ladle_twin_ros.core.ladles import IdentityLog, LadleIdentity
from ladle_twin_ros.core.validation import InputError, positive

TWIN_IDLE = 5.0  # s of load cell stamps without a twin output of an ended charge: it sends no more
MAX_CHARGE_SAMPLES = 200_000  # tilts + load cells kept per charge (~2.7 h at 10 Hz each)
OVER_KEPT = 4  # finished charges remembered, to tell the twin's late outputs of them


@dataclass
class ChargeSamples:
    """What an angle-driven fit of one charge needs: its tilts (rad) and load cells (the HM they
    weigh, kg), by stamp (s), and the HM it was weighed at."""

    tilt_time: list[float] = field(default_factory=list)
    tilt: list[float] = field(default_factory=list)
    cells_time: list[float] = field(default_factory=list)
    cells_hm: list[float] = field(default_factory=list)
    initial_hm_mass: float = math.nan

    def __len__(self) -> int:
        return len(self.tilt_time) + len(self.cells_time)

    def copy(self) -> ChargeSamples:
        return ChargeSamples(list(self.tilt_time), list(self.tilt), list(self.cells_time),
                             list(self.cells_hm), self.initial_hm_mass)

    def longest_gap(self) -> float:
        """s, the longest stretch between two load cell samples."""
        t = self.cells_time
        return float(max((b - a for a, b in itertools.pairwise(t)), default=0.0))


FitC = Callable[[ChargeSamples], float]  # the c that fits a charge best; InputError when none does


@dataclass(frozen=True)
class ChargeSummary:
    """One finished charge (ladle_twin_msgs/ChargeSummary), SI units, stamps in s."""

    charge_id: int
    start: float  # the ladle hooked
    end: float  # set down, the next ladle hooked, or the stream's last sample
    pour_start: float  # the measured HM began to fall (NaN: it never did)
    end_reason: str
    initial_hm_mass: float
    poured_hm_mass: float
    mean_error_percent: float
    mean_error_percent_first75: float
    sample_count: int
    c: float
    optimum_c: float  # NaN: no fit (why: fit_failure)
    longest_input_gap: float
    incomplete: bool
    inputs_missing: bool
    restarted: bool
    joined: bool = False  # the twin joined it mid-pour: compared from then, its initial mass the HM left then
    ladle_id: str = ""  # the plant's ladle tracking (core.ladles; "": not known)
    heat_id: str = ""
    fit_failure: str = ""
    # the charge's tilts and load cells until :meth:`fitted` (then None: they can be large)
    samples: ChargeSamples | None = field(default=None, repr=False, compare=False)

    def fitted(self, fit: FitC) -> ChargeSummary:
        """This summary with the optimum c of its samples (NaN and why, when there is none)."""
        optimum, failure = math.nan, ""
        if self.samples is None:
            failure = "no samples kept"
        elif len(self.samples) >= MAX_CHARGE_SAMPLES:
            failure = f"the charge outgrew {MAX_CHARGE_SAMPLES} samples"
        else:
            try:
                optimum = fit(self.samples)
            except InputError as exc:
                failure = str(exc)
        return replace(self, optimum_c=optimum, fit_failure=failure, samples=None)


@dataclass
class _Charge:
    """A charge of the twin as the log follows it."""

    charge_id: int
    start: float
    initial: float
    c: float
    samples: ChargeSamples
    restarted: bool
    poured: float = 0.0  # the twin's newest
    poured_compared: float = math.nan  # the twin's at the newest load cell sample compared
    pour_start: float = math.nan
    last: ComparisonSample | None = None
    compared_to: float = -math.inf  # stamp of the newest load cell sample compared
    weighed_to: float = -math.inf  # stamp of the ladle's last load cell sample weighing its HM
    twin_passed: bool = False  # a twin output stamped after the end came: nothing more to compare
    twin_heard: float = -math.inf  # the newest load cell stamp when its newest twin output came
    end: float | None = None
    end_reason: str = ""
    incomplete: bool = False
    joined: bool = False
    followed: bool = True  # False: a ladle that poured while the twin gave nothing of it (so far)
    ladle: Charge | None = None  # the log's own tracker's charge of it (its stamps pick its identity)

    def belongs(self, charge_id: int, initial: float) -> bool:
        # the flow reuses a number after a lift without a pour: a new weighing is a new charge
        return self.charge_id == charge_id and self.initial == initial


class ShiftLog:
    """Feed it the load cells (:meth:`add_cells`), the twin's pour states (:meth:`add_pour`) and
    the comparator's samples (:meth:`add_comparison`), in stamp order per stream; each returns
    the summaries that became due, fitted with ``fit`` or, without it, holding their samples
    for the caller's :meth:`ChargeSummary.fitted` (the node fits off its executor)."""

    def __init__(self, empty_ladle_mass: float, capacity: float, limits: ChargeLimits,
                 fit: FitC | None = None, twin_idle: float = TWIN_IDLE) -> None:
        self.tracker = ChargeTracker(empty_ladle_mass, capacity, limits)
        self.limits = limits
        self.fit = fit
        self.twin_idle = positive("twin_idle", twin_idle)
        self.open: _Charge | None = None  # the charge being compared
        self._closing: list[_Charge] = []  # over, waiting for the twin's last outputs of it
        self._ladle = ChargeSamples()  # the samples of the ladle on the hooks, since it was hooked
        self._weighed_to = -math.inf  # the stamp of its newest sample weighing its HM
        self._cells_to = -math.inf  # the newest load cell stamp
        # (charge id, weighed HM) of the charges whose summary was given: a late output of the
        # twin for one of those is no new charge
        self._over: deque[tuple[int, float]] = deque(maxlen=OVER_KEPT)
        self._restarted = False
        self.identities = IdentityLog()  # the plant's ladle tracking (crane/ladle_id)
        self.finished = 0  # summaries given

    @property
    def comparing(self) -> bool:
        """The twin's charge of the ladle on the hooks is open: a load cell sample is compared
        with it. False between the ladle's end and the twin's next charge (the twin trailing: its
        outputs of the last charge may still come, and are no match for the new ladle's)."""
        return self.open is not None

    @property
    def phase(self) -> ChargePhase:
        """Where the ladle on the hooks is in its lifecycle."""
        return self.tracker.phase

    def mark_restarted(self) -> None:
        """The node restarted: the charge it goes on with is flagged."""
        if self.open is not None:
            self.open.restarted = True
        else:
            self._restarted = True

    def add_identity(self, time: float, identity: LadleIdentity) -> None:
        """The plant's ladle tracking named the ladle on the hooks (stamp ``time``, s)."""
        self.identities.add(time, identity)

    def add_cells(self, time: float, hm_mass: float) -> tuple[bool, list[ChargeSummary]]:
        """A finite load cell sample (the HM it weighs, kg): whether it weighs the ladle's hot metal
        (a ladle on the hooks, not being set down: only then is it compared), and the summaries due."""
        before = self.tracker.current
        self._cells_to = time
        self.tracker.add_cells(time, hm_mass)
        now = self.tracker.current
        if before is not None and now is not before:  # the ladle left the hooks, or the next came
            weighed, poured_from = before.initial_hm_mass, before.pour_started_at
            if self.open is None and weighed is not None and poured_from is not None:
                # it poured, and nothing of it from the twin yet: its summary says so, unless the
                # twin's outputs of it come after all (trailing) and it is compared as any other
                self.open = _Charge(before.charge_id, before.hooked_at, weighed, math.nan, self._ladle,
                                    self._restarted, pour_start=poured_from, joined=before.joined,
                                    followed=False, ladle=before)
                self._restarted = False
            self._end(time, "set down" if now is None else NEW_LADLE)
            self._ladle, self._weighed_to = ChargeSamples(), -math.inf
        elif self.open is not None and now is not None and now.charge_id == self.open.charge_id:
            # the twin's first output of it came before the load cells of its hook (the streams
            # reach the node in no set order): the charge began at the hook all the same
            self.open.start = min(self.open.start, now.hooked_at)
            self.open.ladle = now
        weighs_hm = now is not None and self.phase != ChargePhase.SETTING_DOWN
        if weighs_hm:
            self._weighed_to = time
            if len(self._ladle) < MAX_CHARGE_SAMPLES:
                self._ladle.cells_time.append(time)
                self._ladle.cells_hm.append(hm_mass)
        return weighs_hm, self._due(time)

    def add_pour(self, time: float, charge_id: int, tilt: float, initial_hm_mass: float,
                 poured_hm_mass: float, c: float, resumed: bool = False,
                 joined: bool = False) -> tuple[bool, list[ChargeSummary]]:
        """A twin/pour sample: whether it begins a new charge (the comparator's means restart),
        and the summaries due (a new charge flushes the ones before: the twin publishes in order)."""
        charge = next((k for k in (self.open, *reversed(self._closing)) if k is not None
                       and k.belongs(charge_id, initial_hm_mass)
                       and (k.end is None or time <= k.end)), None)
        new = charge is None
        due: list[ChargeSummary] = []
        if charge is None:
            if self.open is not None:  # the twin moved on before this log saw the ladle leave
                self._end(self.open.samples.cells_time[-1] if self.open.samples.cells_time else time,
                          "the next charge began")
            due = [s for k in self._closing if (s := self._summary(k)) is not None]
            self._closing.clear()
            current = self.tracker.current
            ladle = current if current is not None and current.hooked_at <= time else None
            start = ladle.hooked_at if ladle is not None else time
            charge = self.open = _Charge(charge_id, start, initial_hm_mass, c, self._ladle,
                                         self._restarted or resumed, ladle=ladle)
            self._ladle.initial_hm_mass = initial_hm_mass
            self._restarted = False
        self.tracker.add_tilt(time, tilt)
        if not charge.followed:  # the twin's outputs of it came after all
            charge.followed, charge.c = True, c
        charge.twin_heard = self._cells_to
        charge.poured = poured_hm_mass
        charge.restarted = charge.restarted or resumed
        charge.joined = charge.joined or joined
        if len(charge.samples) < MAX_CHARGE_SAMPLES:
            charge.samples.tilt_time.append(time)
            charge.samples.tilt.append(tilt)
        return new, due

    def is_over(self, time: float, charge_id: int, initial_hm_mass: float) -> bool:
        """A twin/pour sample of a charge that is over: its summary was given (the sample came
        later than that), or it is stamped past the end the load cells saw (the twin went on
        without them). Not to be compared, and no new charge."""
        past_end = any(k.belongs(charge_id, initial_hm_mass) and k.end is not None and time > k.end
                       for k in self._closing)
        return past_end or (charge_id, initial_hm_mass) in self._over

    def passed(self, time: float, charge_id: int, initial_hm_mass: float) -> list[ChargeSummary]:
        """A twin/pour sample :meth:`is_over` said is over: the twin went past that charge's end,
        and nothing more of it will be compared. The summaries due."""
        for k in self._closing:
            if k.belongs(charge_id, initial_hm_mass) and k.end is not None and time > k.end:
                k.twin_passed = True
        return self._due(-math.inf)

    def add_comparison(self, time: float, sample: ComparisonSample) -> list[ChargeSummary]:
        """The comparator's sample (of the load cell sample stamped ``time``) of the charge being
        compared (the newest to begin). The summaries due."""
        charge = self.open if self.open is not None else (self._closing[-1] if self._closing else None)
        if charge is None:
            return []
        charge.last = sample
        if time >= charge.compared_to:
            charge.poured_compared = charge.initial - sample.simulated_hm
        charge.compared_to = max(charge.compared_to, time)
        if sample.pouring_started and math.isnan(charge.pour_start):
            charge.pour_start = time
        return self._due(-math.inf)

    def inputs_stopped(self) -> list[ChargeSummary]:
        """Neither load cells nor the twin's outputs came for a while (the caller's clock: a
        replay's end, the PLC away): the twin sends nothing more of the charges that ended, so
        their summaries are due with what was compared. The charge on the hooks stays open."""
        return self._due(math.inf)

    def finish(self, time: float) -> list[ChargeSummary]:
        """The stream ended: the charge on the hooks ends here, incomplete if its ladle was not
        poured out (the measured HM above ``pour_drop`` of the charge)."""
        if self.open is not None:
            last = self.open.last
            self.open.incomplete = bool(last is not None and last.pouring_started and self.phase ==
                                        ChargePhase.POURING and last.measured_hm > self.limits.pour_drop
                                        * self.open.initial)
            self._end(time, "the stream ended")
        due = [s for k in self._closing if (s := self._summary(k)) is not None]
        self._closing.clear()
        return due

    # --- internals ------------------------------------------------------------------------
    def _end(self, time: float, reason: str) -> None:
        if self.open is not None:
            self.open.end, self.open.end_reason = time, reason
            self.open.weighed_to = self._weighed_to
            self._closing.append(self.open)
            self.open = None

    def _due(self, time: float) -> list[ChargeSummary]:
        """The summaries due by load cell stamp ``time`` (-inf: by the comparisons alone; inf: all
        that ended, the inputs stopped)."""
        due = []
        for k in self._closing:
            assert k.end is not None
            if k.twin_passed or k.compared_to >= k.weighed_to:
                due.append(k)
            # the twin idle since the end: a tilt stream sparser than the load cells (a deadband)
            # leaves the last few uncompared; a twin that stopped mid-pour, more than a gap
            elif time >= max(k.end, k.twin_heard) + self.twin_idle:  # inf: the inputs stopped
                if k.weighed_to - k.compared_to > self.limits.max_gap:
                    k.end_reason += (f"; the twin's outputs of it stopped (compared to t = "
                                     f"{k.compared_to:.1f} s, weighed to {k.weighed_to:.1f} s)")
                due.append(k)
        self._closing = [k for k in self._closing if k not in due]
        return [s for k in due if (s := self._summary(k)) is not None]

    def _summary(self, k: _Charge) -> ChargeSummary | None:
        assert k.end is not None
        self._over.append((k.charge_id, k.initial))
        last = k.last
        if not k.followed:
            return self._not_followed(k)
        if last is None or not last.pouring_started:
            return None  # lifted and set down without a pour: no charge
        gap = k.samples.longest_gap()
        self.finished += 1
        # poured by the last load cell sample compared, as offline: the twin's outputs past the
        # ladle's last load cells (it drains on until the next hook) are compared with nothing
        poured = k.poured_compared if math.isfinite(k.poured_compared) else k.poured
        ladle = self._identity(k)
        summary = ChargeSummary(k.charge_id, k.start, k.end, k.pour_start, k.end_reason, k.initial, poured,
                                last.mean_error_percent, last.mean_error_percent_first75, last.sample_count,
                                k.c, math.nan, gap, k.incomplete, bool(gap > self.limits.max_gap),
                                k.restarted, k.joined, ladle.ladle_id, ladle.heat_id,
                                samples=k.samples.copy())  # a fit elsewhere sees no later sample
        return summary if self.fit is None else summary.fitted(self.fit)

    def _not_followed(self, k: _Charge) -> ChargeSummary:
        """A ladle that poured while the twin gave nothing of it: incomplete, and why."""
        assert k.end is not None
        self.finished += 1
        why = ("joined mid-pour, and " if k.joined else "") + "the twin gave no output of it"
        gap = k.samples.longest_gap()
        reason = f"{k.end_reason}; not followed: {why}"
        ladle = self._identity(k)
        return ChargeSummary(k.charge_id, k.start, k.end, k.pour_start, reason, k.initial, math.nan,
                             math.nan, math.nan, 0, math.nan, math.nan, gap, True,
                             bool(gap > self.limits.max_gap), k.restarted, k.joined, ladle.ladle_id,
                             ladle.heat_id, fit_failure="not followed")

    def _identity(self, k: _Charge) -> LadleIdentity:
        """The identity of the charge's ladle (core.ladles): by its hook's stamps when the log saw
        the hook, else by the twin's (no identity from before it then: it may be the last ladle's)."""
        if k.ladle is not None:
            return self.identities.of_charge(k.ladle)
        assert k.end is not None
        return self.identities.pick(k.start, k.start, k.end)
