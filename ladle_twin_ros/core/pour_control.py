"""Closed-loop pouring control: a target flow held by the tilt, tick by tick.

Inverse-model feed-forward with feedback (after Kabasawa & Noda 2022): each tick the wanted
rate is the target plus a correction on the poured-mass error (the reference is the target's
integral since the flow started; the measured is the weighed charge less the hot metal held,
as the online estimator filters the load cells), clipped to [0, ``max_pour_rate``]; the tilt
that pours it is the flow model inverted (:class:`~ladle_twin_ros.core.pour_plan.FlowInverse`)
at the c the caller gives (the online estimate: c is identified while pouring), moved toward at
no more than the tilt-rate limit. The ladle is tilted back early enough that what flows while it
comes back makes the total.

Safety first: on disable, a target that is not a number, an alarm, or inputs older than
``stale_after``, the controller tilts back to upright at the limit rate and says why; it never
asks for more than ``max_pour_rate``, and tilts back if the measured flow stays above it.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour_plan import FlowInverse, tilt_back_pour, tilt_step
from ladle_twin_ros.core.validation import InputError, flow_coefficient, positive

TILT_FEEDBACK = 0.2  # of the gap to the measured tilt taken back each tick


def _at(history: deque[tuple[float, float]], at: float, default: float) -> float:
    """A (time, value) history's value at ``at``, linear between entries; ``default`` before the
    first, the last after it."""
    before = [(t, v) for t, v in history if t <= at]
    if not before:
        return default
    after = [(t, v) for t, v in history if t > at]
    if not after:
        return before[-1][1]
    (t0, v0), (t1, v1) = before[-1], after[0]
    return v0 + (v1 - v0) * (at - t0) / (t1 - t0)


class ControlState(enum.Enum):
    IDLE = "idle"  # waiting for an enabled target
    APPROACH = "approach"  # tilting to the lip
    POURING = "pouring"
    STOPPING = "stopping"  # tilting back: the total reached (or why not, in ``reason``)
    DONE = "done"  # upright again after the total (a new pour after the target is disabled)
    ABORTED = "aborted"  # upright again after a stop for safety (likewise)


@dataclass(frozen=True)
class PourTarget:
    """What to pour (crane/pour_target): kg/s, kg (0: the whole charge), on or off."""

    rate: float
    total: float
    enable: bool


@dataclass(frozen=True)
class ControllerSettings:
    max_pour_rate: float = 3000.0  # kg/s the controller never asks for; held above it: tilt back
    ramp_s: float = 10.0  # s from the flow's start to the target rate
    gain: float = 0.2  # 1/s: kg/s of correction per kg of poured-mass error
    stale_after: float = 1.0  # s without a tilt or an HM sample: tilt back
    rate_hold_s: float = 1.0  # s the measured flow may stay above max_pour_rate

    def __post_init__(self) -> None:
        for name in ("max_pour_rate", "stale_after", "rate_hold_s"):
            positive(name, getattr(self, name))
        for name in ("ramp_s", "gain"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class ControlOutput:
    tilt: float  # rad: the tilt to be at by the next tick
    rate: float  # kg/s asked for (0 unless pouring)
    state: ControlState
    reason: str  # why it stopped ("" while all is well)
    poured: float  # kg, as measured
    reference: float  # kg the target would have poured by now
    base: float  # rad: where this tick's command starts (the command moves from it to ``tilt``)


class PourController:
    def __init__(self, plant: Plant, initial_hm_mass: float, c: float,
                 settings: ControllerSettings = ControllerSettings(), dt: float = 0.1) -> None:
        self.plant, self.settings, self.dt = plant, settings, positive("dt", dt)
        self.initial = positive("initial_hm_mass", initial_hm_mass)
        self.inverse = FlowInverse(tables_for(plant), flow_coefficient("c", c), plant)
        self.state = ControlState.IDLE
        self.reason = ""
        self.goal = 0.0  # the tilt asked for last
        self.base = 0.0  # where the last command started
        self.flow_start: float | None = None
        self.reference = 0.0  # kg the target would have poured since the flow started
        self.last_time: float | None = None
        self._above_since: float | None = None
        self._rearmed = False  # disabled since the last pour ended
        self._history: deque[tuple[float, float]] = deque(maxlen=200)  # (time, reference), 20 s
        self._goals: deque[tuple[float, float]] = deque(maxlen=50)  # (time due, tilt asked), 5 s
        self._now = self._tilt_time = 0.0

    def step(self, time: float, tilt: float, tilt_time: float, hm_mass: float, hm_time: float, c: float,
             target: PourTarget | None, measured_rate: float = 0.0, alarm: str = "") -> ControlOutput:
        """One tick at ``time``: the crane's ``tilt`` (sampled at ``tilt_time``), the HM held
        (``hm_mass`` at ``hm_time``, as the estimator filters it), the current c, the target,
        the flow as the twin measures it and an alarm text ("" if none)."""
        dt = self.dt if self.last_time is None else max(time - self.last_time, 1e-6)
        self.last_time = time
        self._now, self._tilt_time = time, tilt_time
        poured = self.initial - hm_mass if math.isfinite(hm_mass) else math.nan
        stop = self._why_stop(time, tilt_time, hm_time, tilt, hm_mass, c, target, measured_rate, alarm)
        idle = self._follow_lifecycle(stop, target, tilt, poured)
        if idle is not None:
            return idle
        if self.state == ControlState.STOPPING:
            goal = self._toward(tilt, 0.0, dt)
            if goal <= 1e-6 and tilt <= math.radians(0.5):
                done = self.reason.startswith("the total")
                self.state = ControlState.DONE if done else ControlState.ABORTED
            return self._out(goal, 0.0, poured)
        assert target is not None
        return self._pour(time, tilt, hm_mass, hm_time, c, target, dt, poured)

    def _follow_lifecycle(self, stop: str, target: PourTarget | None, tilt: float,
                          poured: float) -> ControlOutput | None:
        """A stop, a re-arm or a new pour's start; the output when there is nothing to do."""
        if stop and self.state in (ControlState.APPROACH, ControlState.POURING):
            self.state, self.reason = ControlState.STOPPING, stop
        ended = self.state in (ControlState.DONE, ControlState.ABORTED)
        if ended and (target is None or not target.enable):
            self._rearmed = True  # the next enable starts a new pour (it says why it ended till then)
        elif ended and self._rearmed and not stop:
            self.state, self._rearmed, self.reference, self.flow_start = ControlState.IDLE, False, 0.0, None
            self._history.clear()
        if self.state in (ControlState.IDLE, ControlState.DONE, ControlState.ABORTED):
            if self.state == ControlState.IDLE and not stop:
                self.state, self.reason = ControlState.APPROACH, ""
            else:  # nothing to do: the crane is left where it is (no command goes out)
                self.goal = self.base = tilt if math.isfinite(tilt) else self.goal
                return self._out(self.goal, 0.0, poured)
        return None

    def _pour(self, time: float, tilt: float, hm_mass: float, hm_time: float, c: float, target: PourTarget,
              dt: float, poured: float) -> ControlOutput:
        """Approach the lip, then the tilt that pours the target rate (with feedback on the poured
        mass), until the total is reached."""
        self.inverse.c = c
        rho = self.plant.hm_density
        volume = hm_mass / rho
        lip = self.inverse.lip_angle(volume, 0.0)
        if self.state == ControlState.APPROACH:
            if tilt < lip - math.radians(0.2):
                return self._out(self._toward(tilt, lip, dt), 0.0, poured)
            self.state, self.flow_start = ControlState.POURING, time
        assert self.flow_start is not None
        want = min(target.rate, self.settings.max_pour_rate)
        since = time - self.flow_start
        if self.settings.ramp_s > 0.0 and since < self.settings.ramp_s:
            want *= since / self.settings.ramp_s
        total = target.total if target.total > 0.0 else self.initial
        held_back = tilt_back_pour(self.inverse.tables, c, self.plant, volume, tilt, self.dt) * rho
        if poured + held_back >= total or hm_mass <= 1e-3 * self.initial:
            self.state, self.reason = ControlState.STOPPING, f"the total {total / 1e3:.1f} t reached"
            return self._out(self._toward(tilt, 0.0, dt), 0.0, poured)
        # the error against the reference when the HM was measured (it arrives late: the pour
        # state's trip, the crane's trail behind the clock); against the newest it would push
        correction = self.settings.gain * (self._reference_at(hm_time) - poured)
        rate = min(max(want + correction, 0.0), self.settings.max_pour_rate)
        after = max(volume - rate / rho * self.dt, 0.0)
        found = self.inverse.tilt_for(after, rate / rho, self.inverse.lip_angle(after, 0.0))
        goal = self.inverse.theta_max if found is None else found
        reached = self._toward(tilt, goal, dt)
        # The reference grows by what the crane can pour: where the tilt rate limit holds the
        # tilt back (a steep ramp), by the flow at the tilt it reaches, so that the shortfall is
        # not repaid later as a flow above the target (no wind-up)
        if reached != goal:
            want = min(want, self.inverse.q(after, reached) * rho)
        self.reference += want * dt
        self._history.append((time, self.reference))
        return self._out(reached, rate, poured)

    def _why_stop(self, time: float, tilt_time: float, hm_time: float, tilt: float, hm_mass: float, c: float,
                  target: PourTarget | None, measured_rate: float, alarm: str) -> str:
        s = self.settings
        if target is None or not target.enable:
            return "disabled"
        if not (math.isfinite(target.rate) and target.rate > 0.0 and math.isfinite(target.total)
                and target.total >= 0.0):
            return (f"a target that is not a rate and a total (rate {target.rate!r} kg/s, total "
                    f"{target.total!r} kg)")
        if alarm:
            return f"alarm: {alarm}"
        ages = (("tilt", time - tilt_time), ("hot metal", time - hm_time))
        stale = [name for name, age in ages if not age <= s.stale_after]
        if stale or not (math.isfinite(tilt) and math.isfinite(hm_mass) and math.isfinite(c)):
            return f"stale or bad inputs ({', '.join(stale) or 'not finite'})"
        if measured_rate > s.max_pour_rate:
            self._above_since = time if self._above_since is None else self._above_since
            if time - self._above_since >= s.rate_hold_s:
                return f"the flow {measured_rate:.0f} kg/s stayed above {s.max_pour_rate:.0f} kg/s"
        else:
            self._above_since = None
        return ""

    def _reference_at(self, at: float) -> float:
        """The reference poured mass at ``at`` (0 before the flow started)."""
        return _at(self._history, at, 0.0)

    def _toward(self, tilt: float, goal: float, dt: float) -> float:
        """The next tilt toward ``goal``, from where the last command went, pulled a little toward
        the measured tilt: the crane's tilt arrives late (the command latency, the pour state's
        trip), so stepping from it would ask for too much each tick and overshoot."""
        base = self.goal
        if math.isfinite(tilt):  # the tilt against what was asked for its own time
            base += TILT_FEEDBACK * (tilt - _at(self._goals, self._tilt_time, tilt))
        self.base = base
        step = tilt_step(base, goal, dt, self.plant)
        self.goal = goal if abs(goal - base) <= step else base + math.copysign(step, goal - base)
        self._goals.append((self._now + dt, self.goal))
        return self.goal

    def _out(self, goal: float, rate: float, poured: float) -> ControlOutput:
        return ControlOutput(goal, rate, self.state, self.reason, poured, self.reference, self.base)


MOVING = (ControlState.APPROACH, ControlState.POURING, ControlState.STOPPING)  # it drives the crane


@dataclass(frozen=True)
class TwinReading:
    """What the twin says, as a controller steps on it."""

    tilt_time: float  # s: when the tilt was so
    hm_mass: float  # kg held
    hm_time: float  # s: when it was so
    c: float


def twin_reading(now: float, silent_for: float, pour_stamp: float, remaining_mass: float, c_default: float,
                 estimate: tuple[float, float, float] | None = None) -> TwinReading:
    """The twin's values of their stamps (the crane model trails the clock); one that fell silent
    is seen by the wall time since its last pour state came (``silent_for`` s), so its values age.
    With an online estimate (stamp, HM held, c) whose c is finite, its filtered HM and its c
    (identified while pouring) are used."""
    measured_at = min(pour_stamp, now - silent_for)
    if estimate is not None and math.isfinite(estimate[2]):
        return TwinReading(measured_at, estimate[1], min(estimate[0], measured_at), estimate[2])
    return TwinReading(measured_at, remaining_mass, measured_at, c_default)


class ChargePours:
    """A controller per charge: a newly weighed charge gets one of its own, once the last one no
    longer moves the ladle (tilting it back), or the crane would keep its last command.
    ``make(initial_hm_mass)`` builds one."""

    def __init__(self, make: Callable[[float], PourController]) -> None:
        self.make = make
        self.controller: PourController | None = None
        self.charge_id = -1
        self._next: tuple[int, float] | None = None  # (charge_id, weighed kg) waiting to start

    def charge_seen(self, charge_id: int, initial_hm_mass: float) -> None:
        """A pour state of charge ``charge_id`` (weighed: ``initial_hm_mass`` > 0)."""
        if charge_id != self.charge_id and initial_hm_mass > 0.0:
            self._next = (charge_id, initial_hm_mass)
            if self.controller is None or self.controller.state not in MOVING:
                self._start_next()

    def stepped(self, out: ControlOutput) -> None:
        """After a step: a controller done with the crane hands over to the next charge's."""
        if out.state not in MOVING:
            self._start_next()

    def _start_next(self) -> None:
        if self._next is not None:
            (self.charge_id, initial), self._next = self._next, None
            self.controller = self.make(initial)
