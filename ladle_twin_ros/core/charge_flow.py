"""The pouring flow over a crane's day: each charge's tilts integrated (Eq. 11-15) from its weighing.

The rules of the flow node, without rclpy, so that the orderings the streams reach it in can be
tested as plain calls:

- the charge lifecycle (:class:`~ladle_twin_ros.core.charges.ChargeTracker`) tells each new
  ladle; its flow starts once it is weighed (or from a given mass), with the configured c, or its
  ladle's own when the ladle tracking named it by then and its charges are known
  (:func:`~ladle_twin_ros.core.ladles.charge_c`; the ladle's finished charges are learnt as they
  come, :meth:`ChargeFlow.learn`);
- a tilt is integrated once the load cells have reached its stamp: a new ladle there (a splice)
  ends this charge first, so its tilt is the next charge's. Load cells late or missing hold back
  the newest tilt only, until the caller gives up waiting (:meth:`ChargeFlow.drain` with
  ``wait_for_cells=False``);
- a tilt stamped before the ladle on the hooks was hooked is the last ladle's (the tilts trailing
  the load cells past a splice): never this charge's. After a splice (the next ladle hooked
  while the last one was on the hooks) the last charge's flow takes them, to the new hook: how
  far the tilts trailed the load cells does not change what either charge pours;
- in hoist mode the crane's tilts from before the weighing are skipped (a restarted node gets the
  crane's kept history); resumed from a checkpoint, those up to it are integrated already;
- a charge joined mid-pour (weighed tilted, :attr:`Charge.joined`) is followed from its weighing:
  the flow starts there with the HM left then, at the tilt interpolated there, and its outputs say
  so; the tilts before are the part of the pour the twin did not see. In hoist mode the crane
  model takes the ladle over at the tilt its hooks' loads tell (:class:`~ladle_twin_ros.core.
  shadow_crane.ShadowCrane`), so the flow meets it tilted and joins it the same way;
- every ``publish_every``-th state is an output, and each sample's last one: the newest the twin
  knows, what a lockstep player waits for, and in hoist mode the answer to the crane state it
  came from (the crane model steps on from that state with its HM,
  :class:`~ladle_twin_ros.core.shadow_crane.ShadowCrane`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from ladle_twin_ros.core.charges import NEW_LADLE, Charge, ChargeTracker, charge_limits
from ladle_twin_ros.core.comparison import weighed_hm_mass
from ladle_twin_ros.core.flow import STAMP_TOLERANCE, AngleDrivenFlow, FlowCheckpoint, FlowState
from ladle_twin_ros.core.ladle_geometry import charge_capacity, tables_for
from ladle_twin_ros.core.ladles import IdentityLog, LadleIdentity, charge_c
from ladle_twin_ros.core.plant import Plant

PENDING_WITHOUT_LADLE = 50  # tilt samples kept while no ladle is hooked (the next one's start)


@dataclass(frozen=True)
class FlowSettings:
    """The flow node's parameters the rules depend on."""

    mode: Literal["angle", "hoist"]
    c: float  # the charge's c until an estimate replaces it
    integration_step: float  # s
    publish_every: int  # states between two outputs within a tilt sample
    initial_hm_mass: float = 0.0  # kg; > 0: given, not weighed
    weigh_window: float = 5.0  # s of load cells a charge is weighed over
    # ladle -> (end stamp s, optimum c) of its charges known (the charge history): its own c
    ladle_charges: dict[str, list[tuple[float, float]]] = field(default_factory=dict)


@dataclass(frozen=True)
class PourOutput:
    """One state to publish, with what the charge's message carries beside it."""

    state: FlowState
    charge_id: int
    initial_hm_mass: float  # kg
    c: float
    resumed: bool  # the charge goes on from a restarted process's checkpoint
    joined: bool = False  # followed from mid-pour: the initial mass is the HM left when it was weighed


@dataclass
class _Run:
    """A charge's flow as it is integrated: what its outputs carry, and its state count."""

    charge_id: int
    initial: float
    c: float
    flow: AngleDrivenFlow
    count: int
    resumed: bool
    joined: bool
    until: float = math.inf  # the last charge's, after a splice: the next ladle's hook


class ChargeFlow:
    """Feed it load cells and tilts as they come (:meth:`add_cells`, :meth:`add_tilt`); each call
    returns the states to publish. :attr:`rejections` and :attr:`notes` collect what the caller
    reports (a rejected sample's reason and detail; a line for the info log) until it takes them."""

    def __init__(self, plant: Plant, settings: FlowSettings) -> None:
        self.plant, self.settings = plant, settings
        self.tracker = ChargeTracker(plant.ladle.empty_mass, charge_capacity(plant),
                                     charge_limits(plant, settings.weigh_window))
        self.charge: Charge | None = None  # the charge being integrated (its ladle on the hooks)
        self.charge_id = 0  # its number (0: none yet)
        self.initial: float | None = None  # its HM at its start, once weighed (kg)
        self.c = settings.c
        self.c_source = "plant"  # the charge's c: the configured ("plant") or its ladle's own
        self.identities = IdentityLog()  # the plant's ladle tracking
        self.ladle_charges = {ladle: list(known) for ladle, known in settings.ladle_charges.items()}
        self.flow: AngleDrivenFlow | None = None
        self.pending: list[tuple[float, float]] = []  # (stamp, tilt) not integrated yet
        self.cells_until = -math.inf  # the newest load cell stamp heard
        self.waiting: float | None = None  # the stamp of the tilt held back for the load cells
        self.count = 0  # states of this charge
        self.skipped_before_weighing = 0
        self.resumed_at: float | None = None
        self.closing: _Run | None = None  # the last charge, spliced: its tilts before the hook
        self.integrated = False  # something was integrated since the caller last saved
        self.rejections: list[tuple[str, str]] = []
        self.notes: list[str] = []

    # --- inputs -----------------------------------------------------------------------------
    def add_cells(self, time: float, main_hoist_kg: float, aux_hoist_kg: float) -> list[PourOutput]:
        hm_mass = weighed_hm_mass(main_hoist_kg, aux_hoist_kg, self.plant)
        if hm_mass is None:
            self.rejections.append(("non_finite_load_cells", "NaN/inf load cell value"))
            return []
        refused = len(self.tracker.refused)
        self.tracker.add_cells(time, hm_mass)
        self.cells_until = max(self.cells_until, time)
        if len(self.tracker.refused) > refused:
            why = f"{self.tracker.refused[-1]}; weighing again from here"
            self.rejections.append(("implausible_charge", why))
        out = self._follow_charge()
        return out + self.drain()

    def add_tilt(self, time: float, tilt: float) -> list[PourOutput]:
        self.tracker.add_tilt(time, tilt)
        closing = self.closing
        if closing is not None and time < closing.until - STAMP_TOLERANCE:
            return self._integrate(closing, time, tilt)  # the load cells are past it: the hook came
        self.closing = None
        self.pending.append((time, tilt))
        if self.tracker.current is None:
            del self.pending[:-PENDING_WITHOUT_LADLE]  # between ladles: kept only for the next hook
        out = self._follow_charge()
        return out + self.drain()

    def add_identity(self, time: float, identity: LadleIdentity) -> None:
        """The plant's ladle tracking named the ladle on the hooks (stamp ``time``, s)."""
        self.identities.add(time, identity)

    def learn(self, ladle_id: str, end: float, optimum_c: float) -> None:
        """A finished charge of a ladle (its end stamp, its optimum c): its next charges' c."""
        known = self.ladle_charges.setdefault(ladle_id, [])
        if math.isfinite(optimum_c) and (end, optimum_c) not in known:
            known.append((end, optimum_c))

    def set_estimate(self, charge_id: int, pouring: bool, c: float) -> None:
        """The newest estimate of this charge's c, while it pours (the estimator's)."""
        if charge_id == self.charge_id and pouring and self.flow is not None:
            self.c = c
            self.flow.set_c(c)

    # --- restarts ---------------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any] | None:
        """What a restarted process needs to go on with the charge (None: nothing poured yet)."""
        charge = self.tracker.current
        if self.flow is None or charge is None or self.initial is None:
            return None
        saved = self.flow.checkpoint()
        if saved is None:
            return None
        return {"initial": self.initial, "flow": asdict(saved), "charge": asdict(charge)}

    def resume(self, saved: dict[str, Any]) -> str:
        """Go on from a previous process's :meth:`checkpoint`: the same charge, the same poured
        mass; tilts older than it are skipped. Returns the line to warn with; raises KeyError,
        TypeError or ValueError when the checkpoint is unusable (nothing changed then)."""
        checkpoint = FlowCheckpoint(**saved["flow"])
        charge = Charge(**saved["charge"])
        initial = float(saved["initial"])
        flow = self._new_flow(initial)
        flow.resume(checkpoint)
        self.initial, self.flow = initial, flow
        held = initial - checkpoint.poured_volume * self.plant.hm_density
        self.tracker.resume(charge, held)
        self.charge, self.charge_id = charge, charge.charge_id
        self.resumed_at = checkpoint.time
        return (f"restarted mid-pour: resumed charge {charge.charge_id} from the checkpoint at t = "
                f"{checkpoint.time:.2f} s ({checkpoint.poured_volume * self.plant.hm_density / 1e3:.1f} t of "
                f"{initial / 1e3:.1f} t poured); tilts missed while down are interpolated")

    # --- the rules --------------------------------------------------------------------------
    def _new_flow(self, initial: float) -> AngleDrivenFlow:
        crane, lad = self.plant.crane, self.plant.ladle
        return AngleDrivenFlow(tables_for(self.plant), self.c, initial / self.plant.hm_density,
                               lad.lip_radius, self.plant.gravity, crane.min_tilt, crane.max_tilt,
                               self.settings.integration_step)

    def _follow_charge(self) -> list[PourOutput]:
        """Start the flow of a newly hooked ladle; take its weighed mass once the tracker has it."""
        charge = self.tracker.current
        if charge is None:
            return []
        # a new ladle (a lift without a pour gives its number to the next ladle: by identity)
        out: list[PourOutput] = []
        if charge is not self.charge:
            out = self._splice(charge)
            self.charge, self.charge_id = charge, charge.charge_id
            self.initial, self.flow, self.count, self.resumed_at = None, None, 0, None
            self.c, self.c_source = self.settings.c, "plant"
            # tilts of the ladle before belong to its charge, not to this one
            self.pending = [p for p in self.pending if p[0] >= charge.hooked_at - STAMP_TOLERANCE]
            if charge.charge_id > 1:
                self.notes.append(f"charge {charge.charge_id}: a ladle hooked at t = "
                                  f"{charge.hooked_at:.1f} s")
        if self.initial is None and self.settings.initial_hm_mass > 0:  # given: not weighed
            self.initial = self.settings.initial_hm_mass
            return out + self.drain()
        if self.initial is None and charge.initial_hm_mass is not None:
            self.initial = charge.initial_hm_mass
            self.c, self.c_source = charge_c(charge, self.identities, self.ladle_charges, self.settings.c)
            if self.c_source == "ladle":
                ladle = self.identities.at_weighing(charge).ladle_id
                self.notes.append(f"charge {charge.charge_id}: ladle {ladle}'s own c, {self.c:.4f}")
            if not charge.joined:
                self.notes.append(f"charge {charge.charge_id} weighed from the load cells: "
                                  f"{charge.initial_hm_mass / 1e3:.1f} t")
            else:
                left = charge.initial_hm_mass / 1e3
                self.notes.append(f"charge {charge.charge_id} joined mid-pour: {left:.1f} t left at t = "
                                  f"{charge.weighed_at:.1f} s, followed from there")
            return out + self.drain()
        return out

    def _splice(self, charge: Charge) -> list[PourOutput]:
        """The next ladle hooked while the last one's flow was being integrated: that flow takes
        the tilts stamped before the hook, those pending now and those still to come."""
        last = self.charge
        self.closing = None
        if last is None or last.end_reason != NEW_LADLE or self.flow is None or self.initial is None:
            return []
        self.closing = _Run(self.charge_id, self.initial, self.c, self.flow, self.count,
                            self.resumed_at is not None, self._joined(last), charge.hooked_at)
        before = [p for p in self.pending if p[0] < charge.hooked_at - STAMP_TOLERANCE]
        return [o for t, tilt in before for o in self._integrate(self.closing, t, tilt)]

    def drain(self, wait_for_cells: bool = True) -> list[PourOutput]:
        """Integrate the pending tilts the rules allow; ``wait_for_cells`` False: the newest too,
        though the load cells have not reached it (they are late or lost)."""
        charge = self.tracker.current
        if self.initial is None or charge is None or charge is not self.charge:
            return []  # not weighed yet, or the ladle is set down
        joined = self._joined(charge)
        if self.flow is None:
            self.flow = self._new_flow(self.initial)
        since = charge.weighed_at if self.settings.mode == "hoist" or joined else None
        if joined and self.count == 0 and not self._start_joined(charge):
            return []
        wait = wait_for_cells and bool(self.pending) and self.pending[-1][0] > self.cells_until
        held = [self.pending.pop()] if wait else []
        self.waiting = held[0][0] if held else None
        self.integrated |= bool(self.pending)
        out: list[PourOutput] = []
        run = _Run(self.charge_id, self.initial, self.c, self.flow, self.count, self.resumed_at is not None,
                   joined)
        for t, tilt in self.pending:
            if t < charge.hooked_at - STAMP_TOLERANCE:  # trailing the load cells past a new hook
                why = f"tilt sample t={t:.3f} s: charge {charge.charge_id} hooked at {charge.hooked_at:.3f} s"
                self.rejections.append(("tilt_of_the_last_ladle", why))
                continue
            if since is not None and t < since:
                self.skipped_before_weighing += 1
                continue
            if self.resumed_at is not None and t <= self.resumed_at:
                continue
            out += self._integrate(run, t, tilt)
        self.count = run.count
        self.pending = held
        return out

    def _integrate(self, run: _Run, t: float, tilt: float) -> list[PourOutput]:
        """A tilt sample into ``run``'s flow: the outputs (every ``publish_every``-th state and the
        sample's last)."""
        states, reason = run.flow.add_sample(t, tilt)
        if reason:
            self.rejections.append((reason, f"tilt sample t={t:.3f} s, {tilt!r} rad"))
            return []
        out = []
        for k, state in enumerate(states):
            run.count += 1
            if run.count % self.settings.publish_every == 0 or k == len(states) - 1:
                out.append(PourOutput(state, run.charge_id, run.initial, run.c, run.resumed, run.joined))
        return out

    def _joined(self, charge: Charge) -> bool:
        """Followed from mid-pour: weighed where it stood (a mass given is no weighing)."""
        return charge.joined and self.settings.initial_hm_mass <= 0.0

    def _start_joined(self, charge: Charge) -> bool:
        """A joined charge's flow starts at its weighing, at the tilt interpolated there between
        the tilts either side (from the first after, if none came before). False: the tilt after
        it has not come yet (the one before is kept for it)."""
        at = charge.weighed_at
        assert at is not None
        before = [p for p in self.pending if p[0] < at - STAMP_TOLERANCE]
        after = [p for p in self.pending if p[0] >= at - STAMP_TOLERANCE]
        if before and not after:
            self.pending = before[-1:]
            return False
        if before and after[0][0] > at + STAMP_TOLERANCE:
            (t0, a0), (t1, a1) = before[-1], after[0]
            after = [(at, a0 + (a1 - a0) * (at - t0) / (t1 - t0)), *after]
        self.pending = after
        return True
