"""Pouring flow over the lip (Eq. 11-15), with the volume limit.

State is the liquid volume V held in the ladle. At tilt theta the ladle holds
V_lad(theta) below the lip plane; the rest, V_r = V - V_lad, stands above it.
Integrating dV/dt = -q is Eq. 12 (dV_r = -q dt - dV_lad) with V_r = V - V_lad
substituted, which gives the paper's "volume limit" for free: back-tilting
raises V_lad, so V_r goes to zero and stays there (no negative V_r, no liquid
created), and poured + held = initial holds exactly.

The head of Eq. 11, h = V_r / A_surf, takes what stands above the lip as a slab
on the lip plane's surface. Towards the empty angle (where the wall below the
lip turns horizontal, 84.7 deg for the reference ladle) A_surf goes to zero and
the slab's head to infinity: the last tonnes would leave within one step, at
hundreds of t/s. No head can exceed the depth of the liquid held (its free
surface above the interior's lowest point; from the empty angle on the lip is
that point and the depth is the head itself), so the head is bounded by it
(:func:`head`): the remainder drains at the lip's Bernoulli rate for the depth
that is left. Below 80 deg the bound is not reached by any head a pour has there,
and Eq. 11 holds as the paper writes it (docs/physics.md, "The empty angle").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ladle_twin_ros.core.ladle_geometry import LadleTables, LipSection
from ladle_twin_ros.core.validation import (
    InputError,
    finite,
    flow_coefficient,
    in_range,
    non_negative,
    positive,
)


def lip_chord(head: float, lip_radius: float) -> float:
    """Eq. 14: L_chord = 2 sqrt(h (2 R_lip - h)).

    Beyond h = R_lip the formula would shrink again; the stream then spans the
    whole lip, so the chord is held at its maximum 2 R_lip.
    """
    h = min(non_negative("head", head), lip_radius)
    return 2.0 * math.sqrt(h * (2.0 * lip_radius - h))


def flow_rate(
    volume_above_lip: float, surface_area: float, c: float, lip_radius: float, gravity: float
) -> tuple[float, float, float]:
    """Eq. 11, 14, 15 as the paper writes them: (q in m^3/s, head h in m, chord in m).

    h = V_r / A_surf (Eq. 11) and q = (2/3) c L_chord sqrt(2 g) h^(3/2), which is
    Eq. 15 written with h. ``c`` may be 0 here (no flow); the pour models require
    c in (0, 1] and bound the head (:func:`head`). With no surface (the ladle
    tilted past its last liquid) and liquid above the lip, the slab's head is
    unbounded: q is returned as infinity.
    """
    v_r = non_negative("volume_above_lip", volume_above_lip)
    area = non_negative("surface_area", surface_area)
    in_range("c", c, 0.0, 1.0)
    non_negative("gravity", gravity)
    positive("lip_radius", lip_radius)
    if v_r == 0.0:
        return 0.0, 0.0, 0.0
    if area <= NO_SURFACE:
        return (math.inf if c > 0.0 else 0.0), math.inf, 2.0 * lip_radius
    h = v_r / area
    return _q(h, c, lip_radius, math.sqrt(2.0 * gravity)), h, lip_chord(h, lip_radius)


NO_SURFACE = 1e-12  # m^2: a free surface at most this is none (the lip's head is then unbounded)
# Two sample times closer than this are one instant. Absolute, not relative: ROS stamps are whole
# nanoseconds (a sample on the grid may arrive 0.5 ns off it), and a float64 wall-clock stamp
# (~1.8e9 s) resolves 0.24 us; a tolerance relative to the stamp would be seconds there.
STAMP_TOLERANCE = 1e-6


def head(tables: LadleTables, volume: float, section: LipSection) -> float:
    """m: the head over the lip of ``volume`` held at ``section``'s tilt: Eq. 11's
    V_r / A_surf, at most :meth:`LadleTables.head_bound` (see the module's docstring),
    which is looked up only where the slab stands higher than the section's free head."""
    capacity, area, free_head, theta = section
    v_r = volume - capacity
    if v_r <= 0.0:
        return 0.0
    slab = v_r / area if area > NO_SURFACE else math.inf
    if slab <= free_head:
        return slab
    bound = tables.head_bound(theta, volume)
    return slab if slab < bound else bound


def _q(head: float, c: float, lip_radius: float, sqrt_2g: float) -> float:
    """Unchecked Eq. 14, 15 for the integrators' inner loops (``head`` finite, >= 0)."""
    h = head if head < lip_radius else lip_radius
    return (4.0 / 3.0) * c * math.sqrt(h * (2.0 * lip_radius - h)) * sqrt_2g * head * math.sqrt(head)


@dataclass(frozen=True)
class FlowState:
    time: float  # s
    tilt: float  # rad
    volume: float  # liquid held, m^3
    poured_volume: float  # m^3
    volume_above_lip: float  # V_r, m^3
    head: float  # h, m
    chord: float  # m
    flow_rate: float  # q, m^3/s (mean over the last step)


def describe_flow(tables: LadleTables, time: float, tilt: float, volume: float, poured_volume: float,
                  mean_flow_rate: float, lip_radius: float) -> FlowState:
    """The state of the liquid held at ``tilt``: what stands above the lip (V_r = V - V_lad),
    its head (bounded, :func:`head`) and the stream's chord (Eq. 11, 14)."""
    section = tables.section(tilt)
    v_r = max(volume - section[0], 0.0)
    h = head(tables, volume, section)
    return FlowState(time, tilt, volume, poured_volume, v_r, h, lip_chord(h, lip_radius) if v_r > 0 else 0.0,
                     mean_flow_rate)


class FlowModel:
    """Integrates Eq. 12 with the midpoint rule, tilt given at each step's ends."""

    def __init__(
        self,
        tables: LadleTables,
        c: float,
        initial_volume: float,
        lip_radius: float,
        gravity: float,
        start_tilt: float = 0.0,
        start_time: float = 0.0,
        poured_volume: float = 0.0,
    ) -> None:
        """``poured_volume``: already poured of ``initial_volume`` (a pour resumed mid-way)."""
        self.tables = tables
        self.c = flow_coefficient("c", c)
        self.lip_radius = positive("lip_radius", lip_radius)
        self.gravity = positive("gravity", gravity)
        self.initial_volume = non_negative("initial_volume", initial_volume)
        full = float(tables.capacity.max())
        if self.initial_volume > full * (1 + 1e-9):
            raise InputError(
                f"initial_volume={initial_volume:.3f} m^3 exceeds the ladle's capacity {full:.3f} m^3"
            )
        if not 0.0 <= poured_volume <= self.initial_volume:
            raise InputError(f"poured_volume={poured_volume!r} must be in [0, initial_volume]")
        self._volume = self.initial_volume - poured_volume
        self._poured = poured_volume
        self.state = self._describe(finite("start_time", start_time), start_tilt, 0.0)

    def _describe(self, time: float, tilt: float, mean_q: float) -> FlowState:
        return describe_flow(self.tables, time, tilt, self._volume, self._poured, mean_q, self.lip_radius)

    def step(self, time: float, tilt: float) -> FlowState:
        """Advance from the last state to ``time`` with the tilt going linearly to ``tilt``."""
        time = finite("time", time)
        tilt = finite("tilt", tilt)
        prev = self.state
        dt = time - prev.time
        if dt < 0.0:
            raise InputError(f"time went backwards: {time} < {prev.time}")
        if dt == 0.0:
            self.state = self._describe(time, tilt, prev.flow_rate)
            return self.state
        section = self.tables.section
        poured = pour_step(
            self.tables, self._volume, dt, section(prev.tilt), section(0.5 * (prev.tilt + tilt)),
            self.tables.lookup(tilt)[0], self.c, self.lip_radius, math.sqrt(2.0 * self.gravity),
        )
        self._volume -= poured
        self._poured += poured
        self.state = self._describe(time, tilt, poured / dt)
        return self.state


def pour_step(
    tables: LadleTables,
    volume: float,
    dt: float,
    start: LipSection,
    mid: LipSection,
    capacity_end: float,
    c: float,
    lip_radius: float,
    sqrt_2g: float,
) -> float:
    """Volume poured in one midpoint step of dV/dt = -q (Eq. 12).

    ``start`` and ``mid`` are the ladle at the step's start and middle tilt, the
    head over the lip bounded as :func:`head` says. The result never exceeds the
    liquid above the lip at the step's end, so the integrator cannot pour liquid
    that sits below the lip.
    """
    above_end = volume - capacity_end
    if above_end <= 0.0:
        return 0.0
    half = 0.0
    if volume > start[0]:
        half = _q(head(tables, volume, start), c, lip_radius, sqrt_2g) * 0.5 * dt
        if not half < volume - start[0]:  # a stream that outruns the step: all above goes
            return above_end
    if volume - half <= mid[0]:
        return 0.0
    poured = _q(head(tables, volume - half, mid), c, lip_radius, sqrt_2g) * dt
    return poured if poured < above_end else above_end


class AngleDrivenFlow:
    """Streaming form of the angle-driven pour, for a node that gets one tilt sample at a time.

    Each new sample closes the interval from the previous one: the flow is
    integrated across it on the grid ``t0 + k dt`` with the tilt interpolated
    linearly, exactly as the offline pipeline does, so its output trails the
    newest sample by one sampling period (2 s for video angles). Bad samples are
    refused with the reason (the caller counts them), never used.
    """

    def __init__(self, tables: LadleTables, c: float, initial_volume: float, lip_radius: float,
                 gravity: float, tilt_min: float, tilt_max: float, dt: float = 0.01) -> None:
        self._args = (tables, c, initial_volume, lip_radius, gravity)
        flow_coefficient("c", c)
        non_negative("initial_volume", initial_volume)
        self.dt = positive("dt", dt)
        self.tilt_min, self.tilt_max = tilt_min, tilt_max
        self.model: FlowModel | None = None
        self._t0 = 0.0
        self._k = 0
        self._last: tuple[float, float] | None = None

    def set_c(self, c: float) -> None:
        """Pour on with ``c`` from here (a twin following an online estimate of it)."""
        tables, _, volume, lip_radius, gravity = self._args
        self._args = (tables, flow_coefficient("c", c), volume, lip_radius, gravity)
        if self.model is not None:
            self.model.c = c

    def add_sample(self, time: float, tilt: float) -> tuple[list[FlowState], str]:
        """States on the grid up to ``time`` (empty with a reason when the sample is refused)."""
        if not (math.isfinite(time) and math.isfinite(tilt)):
            return [], "non_finite"
        if self._last is not None and time <= self._last[0]:
            return [], "time_not_increasing"
        if not self.tilt_min <= tilt <= self.tilt_max:
            return [], "tilt_out_of_range"
        if self._last is None:
            self.model = FlowModel(*self._args, start_tilt=tilt, start_time=time)
            self._t0, self._k, self._last = time, 0, (time, tilt)
            return [self.model.state], ""
        assert self.model is not None
        t_prev, th_prev = self._last
        eps = STAMP_TOLERANCE
        last_k = math.floor((time - self._t0 + eps) / self.dt)
        out: list[FlowState] = []
        for k in range(self._k + 1, last_k + 1):
            t_k = self._t0 + k * self.dt
            if t_k > t_prev + eps:
                frac = (t_k - t_prev) / (time - t_prev)
                out.append(self.model.step(t_k, th_prev + frac * (tilt - th_prev)))
        if self.model.state.time < time - eps:
            out.append(self.model.step(time, tilt))
        self._k = max(self._k, last_k)
        self._last = (time, tilt)
        return out, ""

    def checkpoint(self) -> FlowCheckpoint | None:
        """What :meth:`resume` needs to go on from the last sample, None before the first."""
        if self._last is None or self.model is None:
            return None
        s = self.model.state
        return FlowCheckpoint(self.model.initial_volume, s.poured_volume, s.time, s.tilt, self._t0, self._k)

    def resume(self, checkpoint: FlowCheckpoint) -> None:
        """Go on from a :meth:`checkpoint` of the same pour (a node restarted mid-pour): the
        next sample closes the interval from the checkpoint's, on the same integration grid."""
        if self._last is not None:
            raise InputError("resume: this pour has already started")
        tables, c, _, lip_radius, gravity = self._args
        self.model = FlowModel(tables, c, checkpoint.initial_volume, lip_radius, gravity,
                               start_tilt=checkpoint.tilt, start_time=checkpoint.time,
                               poured_volume=checkpoint.poured_volume)
        self._t0, self._k = checkpoint.grid_origin, checkpoint.grid_index
        self._last = (checkpoint.time, checkpoint.tilt)


@dataclass(frozen=True)
class FlowCheckpoint:
    """A streaming pour's state after its last sample: enough to resume it after a restart."""

    initial_volume: float  # m^3, the charge
    poured_volume: float  # m^3 poured so far
    time: float  # s, the last sample's stamp
    tilt: float  # rad, the last sample's tilt
    grid_origin: float  # s, the integration grid t0 + k dt
    grid_index: int
