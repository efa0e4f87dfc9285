"""A crane's day, charge after charge: the charge lifecycle from the load cells and the tilt.

A charging crane picks up a full ladle, weighs it upright, pours, tilts back, sets the empty
ladle down (hooks only on the load cells) and picks up the next. :class:`ChargeTracker` follows
that from the samples alone:

    NO_LADLE -> HOOKED -> WEIGHED -> POURING -> RETURNED -> SETTING_DOWN -> NO_LADLE (set down)

- **hooked**: the hooks carry more than ``ladle_present`` of an empty ladle beyond their own mass;
- **weighed**: the median of the first ``weigh_window`` s upright (tilt below ``upright_tilt``,
  or not heard yet) and steady (spread below ``weigh_spread`` of the capacity) is the charge, if
  it can be one of this ladle (:class:`~ladle_twin_ros.core.comparison.ChargeWeigher`, the
  flow's rule). A ladle tilted before it was weighed so (the twin started, or its inputs came
  back, mid-pour; or the crane tilted within the weighing window) is weighed where it stands:
  the hooks carry the whole weight at any tilt, so the median of ``JOIN_WINDOW`` s of load cells
  is the hot metal left at the window's middle stamp, and the charge is ``joined`` (the twin
  follows the rest of the pour from there, flagged: its initial mass was not weighed upright);
- **pouring**: the hot metal fell ``pour_drop`` of the charge below it;
- **returned**: upright again, after the pour tilted it out of upright;
- **setting down**: returned, and the hot metal fell ``pour_drop`` of the charge below the least
  the pour left: upright, nothing pours, so the ladle's weight is leaving the hooks (it rests on
  the floor or the car). Its samples weigh no hot metal and are compared with nothing;
- **set down**: the ladle's mass left the hooks. A charge that began to pour is finished here;
  a ladle lifted and set down without a pour yields no charge.

Abrupt transitions (a bag's charges spliced back to back, ``plc-sim --loop`` jumping from an
empty ladle at full tilt to a full one upright): a rise of the hot metal by more than
``new_ladle_rise`` of the ladle's capacity after the pour began is a new ladle; the pour before
it is finished there. A stream that ends mid-pour (the ladle not poured out) finishes its charge
as incomplete. NaN samples
are skipped; each charge keeps its longest gap of the load cells (``input_gap``;
:meth:`Charge.inputs_missing` says whether it exceeds ``max_gap``).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from bisect import bisect_right, insort
from collections import deque
from dataclasses import dataclass
from enum import Enum

from ladle_twin_ros.core.comparison import ChargeWeigher
from ladle_twin_ros.core.plant import ChargeLimits, Plant
from ladle_twin_ros.core.validation import positive

__all__ = ["Charge", "ChargeLimits", "ChargePhase", "ChargeSpan", "ChargeTracker", "charge_limits"]

TILT_HISTORY = 256  # tilt samples kept to tell whether the ladle was upright at a load cell's stamp
JOIN_WINDOW = 1.0  # s of load cells a ladle tilted before its weighing is weighed over, where it stands
UNWEIGHED_KEPT = 1200  # load cell samples kept while a ladle is not weighed (2 min at 10 Hz)
INCOMPLETE = "incomplete: the record ends mid-pour"  # how every output flags Charge.incomplete
NEW_LADLE = "a new ladle came"  # a charge's end_reason when the next ladle was hooked straight after it


class ChargePhase(Enum):
    NO_LADLE = "no ladle"
    HOOKED = "ladle hooked"
    WEIGHED = "weighed"
    POURING = "pouring"
    RETURNED = "returned"
    SETTING_DOWN = "setting down"


def charge_limits(plant: Plant, weigh_window: float) -> ChargeLimits:
    """The plant's lifecycle thresholds with the flow's weighing window (``weigh_window``, s)."""
    return dataclasses.replace(plant.charge_limits, weigh_window=weigh_window)


@dataclass
class Charge:
    """One charge of the day, as the tracker saw it."""

    charge_id: int  # 1, 2, ... since the tracker started
    hooked_at: float  # s, the first sample with this ladle on the hooks
    weighed_at: float | None = None  # s, the first sample of the weighing window (joined: its middle)
    initial_hm_mass: float | None = None  # kg, weighed (joined: the HM left at weighed_at)
    # s, the load cell sample whose stamp completed the weighing (upright: the window's last;
    # joined: the first after the window), whichever stream came first
    weighed_until: float | None = None
    pour_started_at: float | None = None  # s
    setting_down_at: float | None = None  # s, the first sample of the set-down's fall
    ended_at: float | None = None  # s
    incomplete: bool = False  # the stream ended mid-pour
    joined: bool = False  # weighed tilted, mid-pour: the twin follows it from weighed_at
    input_gap: float = 0.0  # s, the longest stretch without load cells during the charge
    end_reason: str = ""
    # s, the previous ladle left the hooks (set down, or this one came straight after it)
    previous_left_at: float = -math.inf

    @property
    def poured(self) -> bool:
        return self.pour_started_at is not None

    def inputs_missing(self, limits: ChargeLimits) -> bool:
        """The load cells were silent longer than ``limits.max_gap`` during the charge."""
        return self.input_gap > limits.max_gap

    def span(self, weigh_window: float) -> ChargeSpan:
        weighed = self.weighed_at if self.weighed_at is not None else self.hooked_at
        ended = self.ended_at is not None and self.end_reason != "the stream ended"
        end = self.ended_at if ended and self.ended_at is not None else math.inf
        compared = self.setting_down_at if self.setting_down_at is not None else math.inf
        return ChargeSpan(self.hooked_at, weighed + weigh_window, end, compared)


class ChargeTracker:
    """Feeds on load cells (the hot metal they weigh, kg) and tilt (rad), in stamp order per
    stream; :attr:`charges` holds every charge that began to pour, :attr:`current` the one on
    the hooks now."""

    def __init__(self, empty_ladle_mass: float, capacity: float, limits: ChargeLimits | None = None) -> None:
        self.empty = positive("empty_ladle_mass", empty_ladle_mass)
        self.capacity = positive("capacity", capacity)
        self.limits = limits or ChargeLimits()
        self.phase = ChargePhase.NO_LADLE
        self.current: Charge | None = None
        self.charges: list[Charge] = []
        self._next_id = 1
        self._tilt: float | None = None
        self._last_cells: float | None = None
        self._newest_cells = -math.inf  # the newest load cell stamp (they may come out of order)
        self._weigher = self._new_weigher()
        self._last_hm = math.nan
        self._low_hm = math.inf  # the least HM since the pour began (a rise above it: a new ladle)
        self._returned_hm = math.inf  # the least HM of the pour, when the ladle was upright again
        self._tilted = False  # tilted out of upright since the pour began
        self._tilts: list[tuple[float, float]] = []  # recent tilt samples, by stamp
        # (stamp, HM) of the load cells since the hook, while it is not weighed: a tilt that comes
        # after them (the streams reach a node in no set order) still tells which weigh it tilted
        self._unweighed: deque[tuple[float, float]] = deque(maxlen=UNWEIGHED_KEPT)
        self._join_from = -math.inf  # a weighing where it stands starts from a tilt after this
        # the load cells resumed after an outage longer than the weighing window, unweighed: the
        # ladle may have tilted meanwhile, so only a tilt stamped after the outage began tells
        self._outage_from = -math.inf
        self._left_at = -math.inf  # the last ladle left the hooks

    @property
    def charge_id(self) -> int | None:
        return self.current.charge_id if self.current is not None else None

    @property
    def refused(self) -> list[str]:
        """Why each weighing window of the current charge was not a charge of this ladle."""
        return self._weigher.refused

    def resume(self, charge: Charge, held_hm: float) -> None:
        """Go on with ``charge`` (a node restarted mid-pour), which holds ``held_hm`` kg: weighed,
        and pouring if it began."""
        self.current = charge
        self._next_id = charge.charge_id
        self.phase = ChargePhase.POURING if charge.poured else ChargePhase.WEIGHED
        self._tilted = charge.poured
        self._low_hm = held_hm if charge.poured else math.inf  # a rise above it: a new ladle

    def add_tilt(self, time: float, tilt: float) -> None:
        if math.isfinite(time) and math.isfinite(tilt):
            self._tilt = tilt
            insort(self._tilts, (time, tilt))
            del self._tilts[:-TILT_HISTORY]
            # a tilt stamped before the pour began (a backlog trailing the load cells: the last
            # ladle's full tilt, this one's upright weighing) says nothing of its return
            pour_start = self.current.pour_started_at if self.current is not None else None
            if self.phase == ChargePhase.HOOKED and not self._upright():
                self._join(self._newest_cells)  # the load cells of the window may be in already
            if self.phase == ChargePhase.POURING and pour_start is not None and time >= pour_start:
                if not self._upright():
                    self._tilted = True
                elif self._tilted:
                    self.phase = ChargePhase.RETURNED
                    self._returned_hm = self._low_hm

    def add_cells(self, time: float, hm_mass: float) -> list[Charge]:
        """A load cell sample (the HM it weighs: gross payload less the empty ladle); returns the
        charges this sample finished."""
        if not (math.isfinite(time) and math.isfinite(hm_mass)):
            return []
        finished: list[Charge] = []
        if self.current is not None and self._last_cells is not None:
            self._gap(time)
        self._last_cells = time
        self._newest_cells = max(self._newest_cells, time)
        self._last_hm = hm_mass
        on_hooks = hm_mass + self.empty > self.limits.ladle_present * self.empty
        if self.phase == ChargePhase.NO_LADLE:
            if on_hooks:
                self._hook(time)
        elif not on_hooks:
            finished += self._end(time, "set down")
        elif self.phase in (ChargePhase.POURING, ChargePhase.RETURNED, ChargePhase.SETTING_DOWN) and \
                hm_mass > self._low_hm + self.limits.new_ladle_rise * self.capacity:
            finished += self._end(time, NEW_LADLE)
            self._hook(time)
        if self.current is None:
            return finished
        if self.phase == ChargePhase.HOOKED:
            self._weigh(time, hm_mass)
        elif self.phase == ChargePhase.WEIGHED:
            assert self.current.initial_hm_mass is not None
            if hm_mass < self.current.initial_hm_mass * (1.0 - self.limits.pour_drop):
                self.current.pour_started_at = time
                self.phase = ChargePhase.POURING
                self._low_hm = hm_mass
                self._tilted = not self._upright_at(time)
        elif self.phase in (ChargePhase.POURING, ChargePhase.RETURNED, ChargePhase.SETTING_DOWN):
            self._low_hm = min(self._low_hm, hm_mass)
            assert self.current.initial_hm_mass is not None
            if self.phase == ChargePhase.RETURNED and \
                    hm_mass < self._returned_hm - self.limits.pour_drop * self.current.initial_hm_mass:
                self.phase = ChargePhase.SETTING_DOWN
                self.current.setting_down_at = time
        return finished

    def finish(self, time: float) -> list[Charge]:
        """The stream ended: a charge still on the hooks that began to pour is incomplete."""
        return self._end(time, "the stream ended", incomplete=True)

    # --- internals ------------------------------------------------------------------------
    def _gap(self, time: float) -> None:
        """The charge's longest gap; and no load cells stamped from the newest before to ``time``
        for longer than the weighing window, the ladle not weighed yet: what was weighed before
        says nothing of the ladle now (it may have tilted, poured): weighed afresh from here,
        upright by a tilt heard since the outage began, or where it stands."""
        assert self.current is not None and self._last_cells is not None
        self.current.input_gap = max(self.current.input_gap, time - self._last_cells)
        last = self._newest_cells
        if self.phase == ChargePhase.HOOKED and time - last > self.limits.weigh_window:
            self._weigher = self._new_weigher()
            self._outage_from = self._join_from = last

    def _upright_at(self, time: float) -> bool:
        """Upright at ``time`` by the last tilt sample stamped at or before it: the streams reach a
        node in no set order (a backlog of tilts may run ahead of the load cells). A ladle is
        hooked upright: a tilt from before its hook is the last ladle's (spliced at full tilt, or
        the crane model's old ladle until it has the new one)."""
        last = self._tilt_at_or_before(time)
        # (the crane model's last state of the old ladle is stamped at the hook, to rounding)
        if last is None or (self.current is not None and last[0] <= self.current.hooked_at + 1e-6):
            return True
        return abs(last[1]) < self.limits.upright_tilt

    def _tilt_at_or_before(self, time: float) -> tuple[float, float] | None:
        """The last tilt sample (stamp, tilt) stamped at or before ``time``."""
        k = bisect_right(self._tilts, (time, math.inf))
        return self._tilts[k - 1] if k else None

    def _upright(self) -> bool:
        # no tilt heard yet counts as upright: a ladle is hooked upright, and the load cells of a
        # charge's first seconds are its weighing whichever stream the twin hears first
        return self._tilt is None or abs(self._tilt) < self.limits.upright_tilt

    def _new_weigher(self) -> ChargeWeigher:
        limits = self.limits
        return ChargeWeigher(limits.weigh_window, self.capacity, limits.weigh_spread * self.capacity)

    def _hook(self, time: float) -> None:
        self.current = Charge(self._next_id, time, previous_left_at=self._left_at)
        self.phase = ChargePhase.HOOKED
        self._weigher = self._new_weigher()
        self._unweighed.clear()
        self._join_from = self._outage_from = -math.inf
        self._low_hm = self._returned_hm = math.inf

    def _weigh(self, time: float, hm_mass: float) -> None:
        """The median of the first ``weigh_window`` s upright, as the flow weighs a charge
        (:class:`~ladle_twin_ros.core.comparison.ChargeWeigher`), if it can be one."""
        assert self.current is not None
        self._unweighed.append((time, hm_mass))
        last = self._tilt_at_or_before(time)
        if self._outage_from > -math.inf and (last is None or last[0] <= self._outage_from):
            self._join(time)  # no tilt heard since the outage: upright or not, that one will tell
            return
        if not self._upright_at(time):
            self._weigher = self._new_weigher()
            self._join(time)
            return
        if self._weigher.add(time, hm_mass) is not None:
            self.current.weighed_at, self.current.weighed_until = self._weigher.start, time
            self.current.initial_hm_mass = self._weigher.result
            self.phase = ChargePhase.WEIGHED

    def _join(self, time: float) -> None:
        """Weigh a ladle tilted before its weighing where it stands: the median of the load cells
        over ``JOIN_WINDOW`` s from the first of them at or after the first tilt sample out of
        upright (the tilt may come back from an outage before the load cells do), the HM left at
        their middle stamp (a falling pour's median is its middle's); it is pouring, or about to.
        By stamps, so whether the tilt or the load cells came first does not matter."""
        assert self.current is not None
        since = max(self.current.hooked_at, self._join_from)
        tilted = next((t for t, a in self._tilts if t > since + 1e-6 and abs(a) >= self.limits.upright_tilt),
                      None)
        if tilted is None:
            return
        after = [(t, m) for t, m in self._unweighed if t >= tilted - 1e-6]
        if not after or time <= after[0][0] + JOIN_WINDOW:
            return  # the window is not over yet
        window = [(t, m) for t, m in after if t <= after[0][0] + JOIN_WINDOW]
        until = min((t for t, _ in after if t > after[0][0] + JOIN_WINDOW), default=time)
        weighed = statistics.median(m for _, m in window)
        if not 0.0 < weighed <= self.capacity:  # no hot metal (or more than a ladle): again from here
            self._join_from = time
            return
        charge = self.current
        charge.weighed_at = charge.pour_started_at = statistics.median(t for t, _ in window)
        charge.initial_hm_mass, charge.joined, charge.weighed_until = weighed, True, until
        self.phase = ChargePhase.POURING
        self._low_hm, self._tilted = min(m for _, m in window), True
        self._unweighed.clear()

    def _end(self, time: float, reason: str, incomplete: bool = False) -> list[Charge]:
        charge, self.current = self.current, None
        was_pouring = self.phase == ChargePhase.POURING
        self.phase = ChargePhase.NO_LADLE
        if charge is not None:
            self._left_at = time
        if charge is None or not charge.poured:
            if charge is not None:  # lifted and set down without a pour: no charge
                self._next_id = charge.charge_id
            return []
        charge.ended_at = time
        charge.end_reason = reason
        # the stream ended while the pour went on, the ladle not yet poured out
        assert charge.initial_hm_mass is not None
        charge.incomplete = bool(incomplete and was_pouring
                                 and self._last_hm > self.limits.pour_drop * charge.initial_hm_mass)
        self.charges.append(charge)
        self._next_id = charge.charge_id + 1
        return [charge]


@dataclass(frozen=True)
class ChargeSpan:
    """A charge in stamp time, as a lockstep player waits on it: its ladle hooked, the flow's
    first answer due (weighed + the weighing window), its end (set down or the next ladle), and
    the set-down's fall, from which nothing is compared."""

    hooked: float
    answers_from: float
    end: float = math.inf
    setting_down: float = math.inf

    @property
    def answered_until(self) -> float:
        """The twin answers the charge's inputs until its set-down's fall (or its end)."""
        return min(self.end, self.setting_down)

    def holds(self, t: float) -> bool:
        return self.hooked <= t < self.answered_until

    def answers(self, t: float) -> bool:
        return self.answers_from < t < self.answered_until
