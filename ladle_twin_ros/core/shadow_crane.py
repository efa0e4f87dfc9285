"""The crane model shadowing a plant: the PyBullet crane stepped on the PLC's commands, ladle by ladle.

The rules of the crane model node, without rclpy, so that the orderings the streams reach it in
can be tested as plain calls:

- the model is advanced to each command's stamp before the command is applied, so commands act
  at the times the PLC stamped them; a command older than the model is applied at once, and said;
- the streams come independently, so a command stamped past where the next load cell sample is
  due waits for it (or for the clock's trail, :meth:`ShadowCrane.tick`), at most ``cells_wait``
  of wall time without them (:class:`~ladle_twin_ros.core.input_wait.InputWait`; the first
  commands wait so for the first load cells): a new ladle shows first in the load cells, and a
  command after its hook belongs to its fresh crane;
- a crane's day brings ladle after ladle and the model's ladle never leaves its hooks, so each new
  ladle (:class:`~ladle_twin_ros.core.charges.ChargeTracker`) gets a fresh crane, upright, holding
  the drives' command, from its hook on, as the offline pipeline replays each charge on a crane of
  its own. The fresh crane is built when the model steps to the hook: building it at once would
  make commands stamped just before the hook, still on their way, late;
- the model starts at the clock's first time (:meth:`ShadowCrane.tick`): what comes before it
  waits for it. Taken from whatever came first, the model's steps and states would fall where the
  streams' arrival order put them (under a replay's ``/clock``, a tick overtaken by the first
  inputs), and no replay would repeat;
- a clock that runs more than ``MAX_CATCH_UP`` ahead of the model (a PLC clock glitch, a paused
  replay) is skipped, not stepped;
- a ladle on the hooks from the first load cell sample is the one the model started with (a run
  begun, or the node restarted, mid-charge): no new ladle;
- a model restarted mid-run has lost the crane's state (rope lengths, angles, drive targets):
  it says so until the next ladle's fresh crane makes that state irrelevant;
- angle mode: the HM left (the flow's) and the friction terms are taken as they come;
- hoist mode: the model drives the flow with its tilt, the flow answers each of its states with
  the HM left then (:class:`~ladle_twin_ros.core.charge_flow.ChargeFlow`), the friction
  estimator each such answer with the terms for that tilt and HM. Taken as they came, the answers
  would act after a delay the machine sets, and no replay would repeat: so the model steps on
  from a state only with its answers, once the state is of a weighed charge (stamped at or after
  the load cell sample that completed the weighing: the load cells up to the state tell, and the
  flow answers from then on). Before, and between charges, it holds what it has. A node whose
  answers stop (none for ``cells_wait`` of wall time while the model waits: a node down) is gone
  without: said, and not waited for again until it answers. One that answers a backlog (the
  states of a weighing window, answered at once when the weighing completes) is waited for: it
  is not down, and going on without it would make the replay depend on the machine's pace.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ladle_twin_ros.core.charges import (
    JOIN_WINDOW,
    NEW_LADLE,
    UNWEIGHED_KEPT,
    Charge,
    ChargeTracker,
    charge_limits,
)
from ladle_twin_ros.core.comparison import weighed_hm_mass
from ladle_twin_ros.core.crane_model import CraneModel, CraneState, DriveCommand
from ladle_twin_ros.core.flow import STAMP_TOLERANCE
from ladle_twin_ros.core.friction import FrictionTerms
from ladle_twin_ros.core.input_wait import InputWait
from ladle_twin_ros.core.kinematics import aux_pin_offset, tilt_from_aux_height
from ladle_twin_ros.core.ladle_geometry import charge_capacity
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError

MAX_CATCH_UP = 10.0  # s of model time stepped at once; beyond, the model skips ahead
CELLS_PERIOD_SAMPLES = 10  # load cell stamps the period is taken from (the least step between them)
NEXT_CELLS_MARGIN = 0.9  # of that period: how far past the newest load cells a command is applied
FLOW, FRICTION = "flow", "friction estimator"  # the answers a hoist-mode model steps on with
COMMANDS_KEPT = 256  # commands kept, to carry a tilt told by the hooks' loads to the window's end


@dataclass(frozen=True)
class ModelSample:
    """One state of the model to publish, at clock time ``time``."""

    time: float  # s, the clock's (model time + origin)
    state: CraneState
    free_surface_level: float | None  # the HM's level then (None: no HM)


class ShadowCrane:
    """Feed it what the plant says as it comes (:meth:`add_command`, :meth:`add_cells`,
    :meth:`tick`, ...); each call returns the model's states due for publishing on the way.
    ``wall`` arguments are a monotonic wall clock (s): the only rule that needs one is how long a
    command waits for load cells. :attr:`rejections` and :attr:`notes` collect what the caller
    reports (a rejected input's reason and detail; a line for the info log)."""

    def __init__(self, plant: Plant, time_step: float, publish_period: float, cells_wait: float,
                 lost_state_at: float | None = None, *, hoist: bool = False,
                 weigh_window: float = 5.0) -> None:
        self.plant, self.time_step = plant, time_step
        self.publish_period, self.cells_wait = publish_period, cells_wait
        self.model = CraneModel(plant, time_step=time_step)
        # weighed as the flow weighs: in hoist mode that tells from when the flow answers
        self.ladles = ChargeTracker(plant.ladle.empty_mass, charge_capacity(plant),
                                    charge_limits(plant, weigh_window))
        self.ladle: Charge | None = None  # the ladle on the model's hooks
        self.hoist = hoist
        self.weighed_by: tuple[Charge, float] | None = None  # a ladle, the stamp its weighing completed at
        self.unanswered: float | None = None  # hoist mode: the state the model is at, until answered
        self.answers: dict[str, list[tuple[float, Any]]] = {FLOW: [], FRICTION: []}  # (stamp, value)
        self.answers_lost: set[str] = set()  # not waited for, until they come again
        # (the state's stamp, the wall time it began to wait): each state waits afresh (one left
        # unanswered for a fresh crane must not make the next ladle's first state late at once)
        self.waiting_since: tuple[float, float] | None = None
        self.answered_wall: dict[str, float] = {}  # when each source last answered, wall time
        self.next_hook: float | None = None  # a new ladle's hook, taken when the model steps to it
        self.hm_mass_heard: tuple[float, float] | None = None  # (stamp, kg) of the last pour state
        self.cells_stamps: deque[float] = deque(maxlen=CELLS_PERIOD_SAMPLES)  # the newest ones
        # a new ladle shows first in the next load cell sample, one period on: what is stamped
        # before that is the old crane's (load cells sparser than the commands hold few of them)
        self.cells_cover = -math.inf
        self.cells_hold = InputWait(cells_wait)
        # hoist mode: (stamp, HM kg, the ladle's pull on the aux hook kg) of the newest load cells,
        # and the stamp at which the hooks' split is to tell the new ladle's tilt
        self.recent_cells: deque[tuple[float, float, float]] = deque(maxlen=UNWEIGHED_KEPT)
        self.pose_due: float | None = None
        # (stamp, how fast the main rope pays out against the aux rope, m/s) of the commands
        # applied: what the hoists did, by the PLC's stamps (not by where the model's steps fell)
        self.rope_rates: deque[tuple[float, float]] = deque(maxlen=COMMANDS_KEPT)
        self.loads = LoadModel(plant, self.model.geometry)
        self.queued: list[tuple[float, DriveCommand]] = []  # commands ahead of the load cells
        self.wanted = -math.inf  # the clock's time less the trail: where the model is to be
        self.origin: float | None = None  # clock time of model time 0
        self.next_publish = 0.0  # model time
        self.lost_state_at = lost_state_at
        self.lag = 0.0  # wall time per model second of the last advance
        self.clamped = 0
        self.rejections: list[tuple[str, str]] = []
        self.notes: list[str] = []
        self._out: list[ModelSample] = []

    @property
    def model_time(self) -> float | None:
        """Where the model is, on the clock (None: it has not started)."""
        return None if self.origin is None else self.origin + self.model.state_time

    def close(self) -> None:
        self.model.close()

    # --- inputs -----------------------------------------------------------------------------
    def add_command(self, t: float, command: DriveCommand, wall: float) -> list[ModelSample]:
        """A hoist command stamped ``t`` (stamps never go back: the caller drops those)."""
        if not command.is_finite:
            self._reject("non_finite_command", "NaN/inf in hoist_cmd; last good command held")
            return []
        if self.origin is not None and t - self.origin < self.model.state_time - self.model.dt:
            late = self.model.state_time - (t - self.origin)
            self._reject("late_command", f"command {late:.3f} s older than the model; applied now")
        self.queued.append((t, command))
        self.cells_hold.expect(wall)  # the PLC's first commands: its load cells come with them
        self._run(wall)
        return self._take()

    def add_cells(self, t: float, main_hoist_kg: float, aux_hoist_kg: float,
                  wall: float) -> list[ModelSample]:
        """A load cell sample: a new ladle there gets a fresh crane; the commands that waited for
        it are applied. NaN/inf tells no ladle (the flow and the comparator report such samples)."""
        hm_mass = weighed_hm_mass(main_hoist_kg, aux_hoist_kg, self.plant)
        if hm_mass is None:
            return []
        heard_before = bool(self.cells_stamps)
        self.cells_hold.heard(wall)
        if not self.cells_stamps or t > self.cells_stamps[-1]:
            gap = t - self.cells_stamps[-1] if self.cells_stamps else 0.0
            if self.hoist and gap > self.ladles.limits.weigh_window:
                # back from an outage longer than a weighing: the crane may have moved unheard
                self.pose_due = t + JOIN_WINDOW
            if self.hoist:  # kept from a little before the model: the load cells may run far ahead
                self.recent_cells.append((t, hm_mass, aux_hoist_kg - self.plant.crane.aux_hook_mass))
                model_at = self.model_time
                while model_at is not None and self.recent_cells and \
                        self.recent_cells[0][0] < model_at - 2.0 * JOIN_WINDOW:
                    self.recent_cells.popleft()
            self.cells_stamps.append(t)
            period = min((b - a for a, b in itertools.pairwise(self.cells_stamps)), default=0.0)
            self.cells_cover = t + NEXT_CELLS_MARGIN * period
        self.ladles.add_cells(t, hm_mass)
        self._note_weighing()
        ladle = self.ladles.current
        model_at = self.model_time
        if ladle is None or ladle is self.ladle:
            pass
        elif not heard_before:  # on the hooks from the first sample: the crane as built holds it
            self.pose_due = ladle.hooked_at + JOIN_WINDOW if self.hoist else None
        elif model_at is not None and not 0.0 < ladle.hooked_at - model_at <= MAX_CATCH_UP:
            self._fresh_crane(ladle.hooked_at, wall)
        else:  # when the model steps to it (the clock may not have started yet)
            self.next_hook = ladle.hooked_at
        self.ladle = ladle if ladle is not None else self.ladle
        self._run(wall)
        return self._take()

    def tick(self, now: float, command_latency: float, wall: float) -> list[ModelSample]:
        """The clock says ``now``: the model goes on to ``now - command_latency`` (time goes on
        while the PLC is silent; a command late by less than the trail is still applied at its
        own stamp)."""
        if self.origin is None:
            self.origin = now  # model time 0 is the first time seen, not that minus the trail
        self.wanted = now - command_latency
        self._run(wall)
        return self._take()

    def late(self, wall: float) -> list[ModelSample]:
        """Called every so often: what waits for load cells or answers late or lost (a PLC outage,
        a node down) goes on without them once they are ``cells_wait`` late."""
        self._run(wall)
        return self._take()

    def set_friction_terms(self, t: float, terms: Sequence[FrictionTerms], wall: float) -> list[ModelSample]:
        """The friction estimator's terms for the crane's state stamped ``t``."""
        try:
            self.model.check_friction_terms(terms)
        except InputError as exc:
            self._reject("bad_friction_terms", str(exc))
            return []
        if not self.hoist:
            self.model.set_friction_terms(terms)
            return []
        return self._answer(FRICTION, t, tuple(terms), wall)

    def add_pour(self, t: float, remaining_mass: float, wall: float) -> list[ModelSample]:
        """The flow's HM left in the ladle, stamped ``t``: the model's ladle mass."""
        if self.origin is not None and t < self.origin:
            return []  # the last ladle's
        try:
            self.model.check_hm_mass(remaining_mass)
        except InputError as exc:
            self._reject("bad_pour_state", str(exc))
            return []
        self.hm_mass_heard = (t, remaining_mass)
        if not self.hoist:
            self.model.set_hm_mass(remaining_mass)
            return []
        return self._answer(FLOW, t, remaining_mass, wall)

    def _answer(self, source: str, t: float, value: Any, wall: float) -> list[ModelSample]:
        heard = self.answers[source]
        if heard and t <= heard[-1][0]:
            return []  # not newer than the last: a restarted node's repeat
        heard.append((t, value))
        self.answered_wall[source] = wall
        if source in self.answers_lost:
            self.answers_lost.discard(source)
            self.notes.append(f"the {source} answers the crane model again (t = {t:.2f} s)")
        self._run(wall)
        return self._take()

    # --- the rules --------------------------------------------------------------------------
    def _run(self, wall: float) -> None:
        """Step the model to the clock's time less its trail, and through each queued command
        (applied at its stamp) as far as the load cells have come. The clock's time is not held:
        what has not come by then is late anyway."""
        while self.queued:
            t, command = self.queued[0]
            if t > max(self.cells_cover, self.wanted) and not self.cells_hold.late(wall):
                break  # a command past where the load cells have come waits for them
            if not self._advance_to(t, wall):
                return  # waiting for the answers to a state before it
            self.queued.pop(0)
            result = self.model.set_command(command)
            held, crane = self.model.command, self.plant.crane
            rate = crane.rope_speed(held.aux_hoist_rpm) - crane.rope_speed(held.main_hoist_rpm)
            self.rope_rates.append((t, rate))
            if result.clamped:
                self.clamped += 1
                self._reject("clamped_command", f"beyond the drive limits: {', '.join(result.clamped)}")
        if math.isfinite(self.wanted):
            self._advance_to(self.wanted, wall)

    def _advance_to(self, t: float, wall: float) -> bool:
        """Step the model to ``t`` (clock time); False: it stopped short, waiting for answers."""
        if self.origin is None:
            return False  # the clock has not started: the model starts at its first time (tick)
        if self.next_hook is not None and t >= self.next_hook:
            hook, self.next_hook = self.next_hook, None
            if not self._fresh_crane(hook, wall):
                self.next_hook = hook
                return False
        target = t - self.origin
        behind = target - self.model.state_time
        if behind <= 0.0:
            return True
        if behind > MAX_CATCH_UP:
            self._reject("clock_jump", f"clock ran {behind:.1f} s ahead of the model; skipping ahead")
            self.model.skip_to(target - MAX_CATCH_UP)
            self.unanswered = None
        started = time.perf_counter()
        # to ``t`` on the clock: a takeover on the way (:meth:`_posed`) starts a crane of its own time
        while (target := t - self.origin) > self.model.state_time + 1e-9:
            if self.pose_due is not None and self.origin + self.model.state_time >= self.pose_due - 1e-9:
                if not self._posed(wall):
                    return False
                continue
            stop = min(target, self.next_publish)
            if self.pose_due is not None and self.pose_due - self.origin > self.model.state_time + 1e-9:
                stop = min(stop, self.pose_due - self.origin)
            if self.hoist and not self._may_step(self.origin + stop, wall):
                return False
            self.model.run_for(max(stop - self.model.state_time, self.model.dt))
            if self.model.state_time >= self.next_publish - 1e-9:
                self._emit()
                self.next_publish += self.publish_period
        self.lag = (time.perf_counter() - started) / behind
        return True

    def _emit(self) -> None:
        assert self.origin is not None
        s = self.model.state()
        self.ladles.add_tilt(self.origin + s.time, s.tilt)
        self._note_weighing()
        self._out.append(ModelSample(self.origin + s.time, s, self.model.free_surface_level))
        if self.hoist:
            self.unanswered = self.origin + s.time

    def _note_weighing(self) -> None:
        """The ladle's weighing completed (a load cell sample, or a tilt of a ladle met tilted,
        completes it): its answers are due from the stamp that completed it, whichever came first."""
        ladle = self.ladles.current
        if ladle is not None and ladle.weighed_until is not None and \
                (self.weighed_by is None or self.weighed_by[0] is not ladle):
            self.weighed_by = (ladle, ladle.weighed_until)

    def _due(self, t: float) -> bool:
        """The flow answers the crane state stamped ``t``: its charge was weighed by then. A state
        stamped before the current ladle's hook is the last ladle's, which the flow follows up to
        that hook when the new ladle came straight after it (:class:`ChargeFlow`'s splice): judged
        by the ladle the stamp belongs to, not by how far the load cells have come meanwhile."""
        ladle = self.ladles.current
        if ladle is not None and t < ladle.hooked_at - STAMP_TOLERANCE:
            last = self.ladles.charges[-1] if self.ladles.charges else None
            return (last is not None and last.end_reason == NEW_LADLE and last.weighed_until is not None
                    and last.hooked_at - STAMP_TOLERANCE <= t and t >= last.weighed_until - STAMP_TOLERANCE)
        weighed = self.weighed_by
        return (ladle is not None and weighed is not None and weighed[0] is ladle
                and t >= max(ladle.hooked_at, weighed[1]) - STAMP_TOLERANCE)

    def _posed(self, wall: float) -> bool:
        """Hoist mode, ``JOIN_WINDOW`` s after a ladle's hook: the hooks' split (Eq. 8 inverted,
        :meth:`LoadModel.tilt_for_aux_load`, the medians of that window) tells its tilt at the
        window's middle. A ladle hooked upright is the model's; one the twin met tilted (it
        started, or the model's crane was fresh, mid-pour) puts the crane at that tilt, carried
        to the window's end by what the hoists were commanded since (:meth:`_carried`), with the
        HM weighed, from the window's end on. The same after an outage of the load cells longer than
        a weighing (the crane may have moved meanwhile, its commands unheard). False: the
        window's last load cells have not come (nor are they late)."""
        assert self.pose_due is not None
        due = self.pose_due
        if (not self.recent_cells or self.recent_cells[-1][0] < due - STAMP_TOLERANCE) and \
                not self.cells_hold.late(wall):
            return False
        self.pose_due = None
        window = [c for c in self.recent_cells if due - JOIN_WINDOW < c[0] <= due + STAMP_TOLERANCE]
        if not window:
            return True
        middle = statistics.median(t for t, _, _ in window)
        hm_mass = max(statistics.median(hm for _, hm, _ in window), 0.0)
        if hm_mass / self.plant.hm_density > self.model.geometry.full_volume:
            return True  # no ladle's weight: the comparator and the flow say what the cells are
        told = self.loads.tilt_for_aux_load(hm_mass / self.plant.hm_density,
                                            statistics.median(aux for _, _, aux in window))
        if told is None:
            return True
        tilt = self._carried(told, middle, due)
        if abs(tilt - self.model.tilt()) <= self.ladles.limits.upright_tilt or \
                not self.plant.crane.min_tilt <= tilt <= self.plant.crane.max_tilt:
            return True
        # at the window's end, not at the model's step past it: the model's steps fall where the
        # clock first came, the window's end where the load cells say (a model that ran on
        # without load cells, by the wall clock, is taken over where it is)
        at = self.model_time
        assert at is not None
        start = due if at - due < self.model.dt else at
        self.notes.append(f"the ladle hangs at {math.degrees(told):.1f} deg by its hooks' loads from t = "
                          f"{due - JOIN_WINDOW:.1f} s (the model at {math.degrees(self.model.tilt()):.1f}): "
                          f"the crane taken over at {math.degrees(tilt):.1f} deg at t = {start:.1f} s with "
                          f"{hm_mass / 1e3:.1f} t")
        self._new_crane(start, tilt, hm_mass)
        return True

    def _carried(self, tilt: float, since: float, until: float) -> float:
        """``tilt`` at stamp ``since``, carried to ``until`` by the hoists' commands (held from
        their stamps; vertical ropes: the aux pin rises against the trunnion as the main rope pays
        out or the aux rope is hauled in)."""
        moved, rate, at = 0.0, 0.0, since
        for stamp, r in self.rope_rates:
            if stamp > since:
                moved += rate * (min(stamp, until) - at)
                at = min(stamp, until)
            rate = r
            if stamp >= until:
                break
        moved += rate * (until - at)
        return float(tilt_from_aux_height(float(aux_pin_offset(tilt, self.plant)[1]) + moved, self.plant))

    def _may_step(self, until: float, wall: float) -> bool:
        """Hoist mode: the model may step on to ``until`` (clock time): the load cells have come
        that far (a new ladle hooked before it, or a charge weighed by the state it is at, would
        show), and the state it is at has its answers taken (the HM left, the friction terms), or
        none are due. False: it waits for them."""
        if until > self.cells_cover + STAMP_TOLERANCE and not self.cells_hold.late(wall):
            return False
        return self._answers_taken(wall)

    def _answers_taken(self, wall: float) -> bool:
        t = self.unanswered
        if t is None:
            return True
        if not self._due(t):
            self.unanswered = None
            return True
        missing = [source for source, heard in self.answers.items()
                   if source not in self.answers_lost and (not heard or heard[-1][0] < t - STAMP_TOLERANCE)]
        if missing:
            if self.waiting_since is None or self.waiting_since[0] != t:
                self.waiting_since = (t, wall)
            since = self.waiting_since[1]
            silent = [source for source in missing
                      if wall - max(since, self.answered_wall.get(source, since)) > self.cells_wait]
            if silent:
                self.answers_lost.update(silent)
                self._reject("answer_late", f"no answer of the {' or '.join(silent)} for {self.cells_wait:g} "
                             f"s while the crane state at t = {t:.2f} s waited: going on with what it holds")
            if len(silent) < len(missing):
                return False
        self.waiting_since = None
        self.unanswered = None
        for source, heard in self.answers.items():
            taken = [a for a in heard if a[0] <= t + STAMP_TOLERANCE]
            if taken:
                del heard[:len(taken) - 1]  # the newest taken one stays: a later state may need it again
                if source == FLOW:
                    self.model.set_hm_mass(taken[-1][1])
                else:
                    self.model.set_friction_terms(taken[-1][1])
        return True

    def _reject(self, kind: str, detail: str) -> None:
        self.rejections.append((kind, detail))

    def _take(self) -> list[ModelSample]:
        out, self._out = self._out, []
        return out

    def _fresh_crane(self, hooked_at: float, wall: float) -> bool:
        """A new ladle on the hooks at ``hooked_at``: the crane as built, upright, holding the
        drives' command, from then on (or from the model's time, if it is past that already).
        False: the last ladle's crane waits for answers short of the hook. In hoist mode the
        hooks' split tells, ``JOIN_WINDOW`` s on, whether the ladle came tilted (:meth:`_posed`)."""
        model_at = self.model_time
        assert model_at is not None  # the model has started: a hook before that waits for it
        if hooked_at - model_at > MAX_CATCH_UP:
            hooked_at = model_at  # a stamp far ahead of the model moves no clock: the crane starts now
        elif not self._advance_to(hooked_at, wall):  # the last ladle up to the new one's hook
            return False
        at = self.model_time
        assert at is not None
        start = max(hooked_at, at)
        self._new_crane(start)
        if self.hm_mass_heard is not None and self.hm_mass_heard[0] >= start:
            self.model.set_hm_mass(self.hm_mass_heard[1])  # the new ladle's, heard before its hook
        self.pose_due = hooked_at + JOIN_WINDOW if self.hoist else None
        if self.lost_state_at is not None:
            self.notes.append(f"a new ladle hooked at t = {hooked_at:.1f} s: a fresh crane, so the "
                              "state lost at the restart no longer matters")
            self.lost_state_at = None
        return True

    def _new_crane(self, start: float, tilt: float = 0.0, hm_mass: float | None = None) -> None:
        """A crane as built (at ``tilt``, holding ``hm_mass``) from clock time ``start`` on,
        holding the drives' command."""
        command = self.model.command
        self.model.close()
        self.model = CraneModel(self.plant, time_step=self.time_step, hm_mass=hm_mass, tilt=tilt)
        self.model.set_command(command)
        self.origin, self.next_publish = start, 0.0
        self.unanswered = None
