"""A pour planned from a target flow: the inverse of the pouring model (Eq. 11-15).

Given the charge's hot metal, c and a target mass flow profile (a ramp up to a steady rate, or
a table of time -> kg/s) with the total to pour, :func:`plan_pour` returns the tilt trajectory
whose flow through the twin's own model (:class:`~ladle_twin_ros.core.flow.FlowModel`) is that
target: at each step the desired q gives the head h (Eq. 15 inverted), the head the volume
that must stand above the lip (Eq. 11: V_r = h A_surf), and that volume the tilt (V - V_lad(theta)
= V_r, solved on the ladle tables). The tilt rate is held within what the aux hoist and trolley
can do at that tilt (their speed limits through the pin's kinematics); near the end the ladle
is tilted back early enough that what flows while it comes back makes the total (or, for the
whole charge, tipped out to its limit until it is empty). Where a target cannot be met it says
so (:attr:`PourPlan.unmet`) instead of clipping silently: a rate beyond what the tilt limit
gives, a tilt faster than the drives, a total larger than the charge.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ladle_twin_ros.core.flow import FlowModel, _q, head
from ladle_twin_ros.core.friction import FrictionEstimator
from ladle_twin_ros.core.kinematics import CommandSeries, FloatArray, aux_pin_offset, commands_from_tilt
from ladle_twin_ros.core.ladle_geometry import LadleTables, tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, flow_coefficient, positive

STEP = 0.1  # s, the plan's time step (the PLC's command period)
RATE_TOLERANCE = 0.01  # of the target: a planned rate further below it is "unmet"
HOLD_S = 5.0  # s upright after the pour (the ladle back at rest)
EMPTY_SHARE = 0.05  # of the charge left: the tip-out (its rate dies away, whatever the tilt)
TIP_OUT_MARGIN_DEG = 5  # below the tilt where the joint loads stop being physical
NEARLY_EMPTY = 0.15  # of the charge left: a rate not met then is "the ladle nearly empty"


@dataclass(frozen=True)
class FlowTarget:
    """What to pour: ``rate`` kg/s reached linearly in ``ramp_s``, or ``profile`` (time s,
    kg/s) pairs from the pour's start, linear between; ``total`` kg (None: the whole charge,
    tipped out at the end)."""

    rate: float = 2500.0
    ramp_s: float = 10.0
    total: float | None = None
    profile: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.profile:
            times = [t for t, _ in self.profile]
            if any(not (math.isfinite(t) and math.isfinite(q) and q >= 0.0) for t, q in self.profile):
                raise InputError("pour profile: times and rates must be finite, rates >= 0 kg/s")
            if times[0] != 0.0 or any(b <= a for a, b in itertools.pairwise(times)):
                raise InputError("pour profile: times must start at 0 s and increase")
        else:
            positive("target rate", self.rate)
            if not (math.isfinite(self.ramp_s) and self.ramp_s >= 0.0):
                raise InputError(f"ramp must be >= 0 s, got {self.ramp_s!r}")
        if self.total is not None:
            positive("total to pour", self.total)

    def at(self, t: float) -> float:
        """Target kg/s at ``t`` s after the flow started."""
        if self.profile:
            times, rates = zip(*self.profile, strict=True)
            return float(np.interp(t, times, rates))
        return self.rate if t >= self.ramp_s else self.rate * t / self.ramp_s if self.ramp_s else self.rate

    @property
    def steady_from(self) -> float:
        """s after the flow started from which the target is steady (the RMS is taken there)."""
        return self.profile[-1][0] if self.profile else self.ramp_s


@dataclass(frozen=True)
class PourPlan:
    time: FloatArray  # s, from the plan's start (the ladle upright)
    tilt: FloatArray  # rad
    target_rate: FloatArray  # kg/s wanted (0 before the flow starts and while tilting back)
    planned_rate: FloatArray  # kg/s the model gives along the tilt
    hm_mass: FloatArray  # kg held
    commands: CommandSeries  # the hoist and trolley commands that make the tilt
    flow_start: float  # s: the lip reached (the flow starts)
    steady: tuple[float, float]  # s: the span of steady target (the RMS is taken there)
    tilt_back: float  # s: tilting back began (or tipping out, for the whole charge)
    unmet: tuple[str, ...]  # what the plan could not do, in words

    @property
    def poured(self) -> float:
        return float(self.hm_mass[0] - self.hm_mass[-1])


def max_tilt_rate(tilt: float, plant: Plant) -> float:
    """rad/s the crane may tilt the ladle at ``tilt``: the plant's tilt-rate limit, and what the
    aux hoist's rope speed and the aux trolley's speed allow through the pin's motion
    (dz/dtheta, dx/dtheta), with a margin so the drives' own loops do not saturate."""
    crane = plant.crane
    eps = 1e-4
    (x0, x1), (z0, z1) = aux_pin_offset(np.array([tilt - eps, tilt + eps]), plant)
    dx, dz = abs(float(x1 - x0)) / (2 * eps), abs(float(z1 - z0)) / (2 * eps)
    rope = crane.rope_speed(crane.max_hoist_rpm)
    drives = min(rope / dz if dz > 1e-9 else math.inf,
                 crane.max_trolley_speed / dx if dx > 1e-9 else math.inf)
    return min(crane.max_tilt_rate, 0.9 * drives)


def tilt_step(theta: float, toward: float, dt: float, plant: Plant) -> float:
    """The most the tilt may move toward ``toward`` in ``dt``: the rate limit over the step."""
    rate = max_tilt_rate(theta, plant)
    ahead = theta + math.copysign(rate * dt, toward - theta)
    return min(rate, max_tilt_rate(ahead, plant), max_tilt_rate(0.5 * (theta + ahead), plant)) * dt


def tip_out_limit(plant: Plant) -> float:
    """The largest tilt (rad, 1 deg steps, less a 5 deg margin, within the crane's range) at which
    the joint loads stay physical for any fill (Eq. 5-10 give no negative normal force): beyond
    it the crane model's friction is outside its validity (here: about 110 deg)."""
    estimator = FrictionEstimator(plant)
    fills = (0.0, 0.1 * plant.hm_mass, plant.hm_mass)
    last = 0
    for deg in range(0, math.floor(math.degrees(plant.crane.max_tilt)) + 1):
        try:
            for hm in fills:
                estimator.at(math.radians(deg), hm)
        except InputError:
            break
        last = deg
    return min(plant.crane.max_tilt, math.radians(max(last - TIP_OUT_MARGIN_DEG, 0)))


class FlowInverse:
    """theta for a wanted flow at the held volume (Eq. 11, 14, 15 inverted on the tables)."""

    def __init__(self, tables: LadleTables, c: float, plant: Plant) -> None:
        self.tables, self.c = tables, c
        self.lip_radius, self.sqrt_2g = plant.ladle.lip_radius, math.sqrt(2.0 * plant.gravity)
        self.theta_max = min(tip_out_limit(plant), tables.theta_max)

    def q(self, volume: float, theta: float) -> float:
        h = head(self.tables, volume, self.tables.section(theta))
        return _q(h, self.c, self.lip_radius, self.sqrt_2g)

    def lip_angle(self, volume: float, lo: float) -> float:
        """The tilt at which the liquid reaches the lip (V_lad(theta) = V)."""
        return _bisect(lambda th: volume - self.tables.lookup(th)[0], lo, self.theta_max)

    def tilt_for(self, volume: float, q: float, lo: float) -> float | None:
        """The tilt >= ``lo`` (the lip angle) that pours ``q`` m^3/s, None beyond the tilt limit."""
        if q <= 0.0:
            return lo
        if self.q(volume, self.theta_max) < q:
            return None
        return _bisect(lambda th: self.q(volume, th) - q, lo, self.theta_max)


def _bisect(f: Callable[[float], float], lo: float, hi: float, tol: float = 1e-7) -> float:
    """The root of increasing ``f`` on [lo, hi] (lo if f(lo) >= 0, hi if f(hi) <= 0)."""
    if f(lo) >= 0.0:
        return lo
    if f(hi) <= 0.0:
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if f(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class _Trajectory:
    """The plan as it is stepped: the flow model along the tilt, one sample per ``dt``."""

    def __init__(self, flow: FlowModel, plant: Plant, dt: float, hm_mass: float) -> None:
        self.flow, self.plant, self.dt, self.rho = flow, plant, dt, plant.hm_density
        self.times, self.tilts, self.wanted, self.rates, self.masses = [0.0], [0.0], [0.0], [0.0], [hm_mass]
        self.limited: list[float] = []  # times the tilt rate limit held the tilt back

    @property
    def t(self) -> float:
        return self.times[-1]

    @property
    def theta(self) -> float:
        return self.tilts[-1]

    def advance(self, theta: float, want: float) -> None:
        t = self.t + self.dt
        state = self.flow.step(t, theta)
        self.times.append(t)
        self.tilts.append(theta)
        self.wanted.append(want)
        self.rates.append(state.flow_rate * self.rho)
        self.masses.append(state.volume * self.rho)

    def tilt_to(self, goal: float, until: float = math.inf) -> None:
        """To ``goal`` at the drives' pace, pouring no target (or until ``until`` s)."""
        while abs(goal - self.theta) > 1e-9 and self.t < until:
            step = tilt_step(self.theta, goal, self.dt, self.plant)
            theta = min(goal, self.theta + step) if goal > self.theta else max(goal, self.theta - step)
            self.advance(theta, 0.0)


def plan_pour(plant: Plant, hm_mass: float, c: float, target: FlowTarget, dt: float = STEP,
              max_duration: float = 900.0) -> PourPlan:
    """The tilt, rates and commands that pour ``target`` from a ladle holding ``hm_mass`` kg
    with flow resistance ``c``, upright at t = 0 (see the module's docstring)."""
    flow_coefficient("c", c)
    positive("hot metal mass", hm_mass)
    tables = tables_for(plant)
    rho = plant.hm_density
    inv = FlowInverse(tables, c, plant)
    unmet: list[str] = []
    total = target.total if target.total is not None else hm_mass
    whole = target.total is None
    if total > hm_mass:
        unmet.append(f"the total {total / 1e3:.1f} t is more than the charge's {hm_mass / 1e3:.1f} t: "
                     "the ladle is emptied")
        total, whole = hm_mass, True
    traj = _Trajectory(FlowModel(tables, c, hm_mass / rho, plant.ladle.lip_radius, plant.gravity), plant, dt,
                       hm_mass)
    traj.tilt_to(inv.lip_angle(hm_mass / rho, 0.0))  # up to the lip at the drives' pace
    flow_start = traj.t
    rate_short = _pour_target(traj, inv, target, total, whole, hm_mass, max_duration, unmet)
    tilt_back = traj.t
    if whole:  # tip out: to the limit, held until it is empty (or the time is up)
        traj.tilt_to(inv.theta_max, until=max_duration)
        while traj.flow.state.volume * rho > 1e-4 * hm_mass and traj.t < max_duration:
            traj.advance(traj.theta, 0.0)
    traj.tilt_to(0.0)  # back upright at the drives' pace
    for _ in range(round(HOLD_S / dt)):
        traj.advance(0.0, 0.0)
    time, tilt, held = np.array(traj.times), np.array(traj.tilts), np.array(traj.masses)
    commands = commands_from_tilt(time, tilt, plant)
    if commands.clamped:
        unmet.append(f"{commands.clamped} command samples beyond the drive limits (clamped)")
    # a whole charge's last EMPTY_SHARE: its flow dies away as the ladle empties, whatever the tilt
    ending = float(time[np.argmax(held <= EMPTY_SHARE * hm_mass)]) if whole else tilt_back
    steady = (flow_start + target.steady_from, min(tilt_back, ending))
    if rate_short is None:
        unmet.extend(_shortfall(traj, steady, flow_start, hm_mass))
    return PourPlan(time, tilt, np.array(traj.wanted), np.array(traj.rates), held, commands, flow_start,
                    steady, tilt_back, tuple(unmet))


def _pour_target(traj: _Trajectory, inv: FlowInverse, target: FlowTarget, total: float, whole: bool,
                 hm_mass: float, max_duration: float, unmet: list[str]) -> float | None:
    """From the lip on, the tilt that pours the target's rate at each step's end, until the total
    (tilting back from then pours the rest) or the ladle is empty; what it could not do goes to
    ``unmet``. Returns when the lip first could not give the rate (None: it always could)."""
    plant, dt, rho = traj.plant, traj.dt, traj.rho
    flow_start = traj.t
    rate_short: float | None = None
    while traj.t < max_duration:
        t, theta = traj.t, traj.theta
        volume = traj.flow.state.volume
        poured = hm_mass - volume * rho
        near = total - poured < 60.0 * max(traj.wanted[-1], 1.0)  # within a minute of flow of the total
        if not whole and near and \
                poured + tilt_back_pour(inv.tables, inv.c, plant, volume, theta, dt) * rho >= total:
            break
        want = target.at(t + dt - flow_start)
        left = volume * rho
        if whole and left <= 1e-4 * hm_mass:
            break
        # the tilt that pours the wanted rate at the step's end, with what is held then: the tilt
        # goes linearly to it, so each sample of the plan lies on the target's trajectory
        after = max(volume - want / rho * dt, 0.0)
        goal = inv.tilt_for(after, want / rho, inv.lip_angle(after, 0.0))
        if goal is None:
            if rate_short is None and not (whole and left <= EMPTY_SHARE * hm_mass):
                rate_short = t
                nearly = left <= NEARLY_EMPTY * hm_mass
                why = "the ladle nearly empty" if nearly else "a rate too high for the lip"
                unmet.append(f"from {t - flow_start:.0f} s of pouring ({left / 1e3:.1f} t left) even the "
                             f"tilt limit {math.degrees(inv.theta_max):.0f} deg gives less than {want:.0f} "
                             f"kg/s: {why}")
            if whole:
                break  # the rest is the tip-out: no tilt gives more than the limit's flow
            goal = inv.theta_max
        step = tilt_step(theta, goal, dt, plant)
        if abs(goal - theta) > step:
            goal = theta + math.copysign(step, goal - theta)
            traj.limited.append(t + dt)
        traj.advance(goal, want)
    else:
        unmet.append(f"not done within {max_duration:.0f} s")
    return rate_short


def _shortfall(traj: _Trajectory, steady: tuple[float, float], flow_start: float,
               hm_mass: float) -> list[str]:
    """Where the steady part's planned rate falls short of the target, and why, in words."""
    time, held = np.array(traj.times), np.array(traj.masses)
    worst = _rate_short(time, np.array(traj.wanted), np.array(traj.rates), steady)
    if worst is None:
        return []
    at, short = worst
    k = int(np.searchsorted(time, at))
    if any(abs(x - at) < 1.5 * traj.dt for x in traj.limited):
        limit = math.degrees(traj.plant.crane.max_tilt_rate)
        why = f"the tilt rate limit ({limit:.1f} deg/s, or the drives') held it back"
    elif held[k] <= NEARLY_EMPTY * hm_mass:
        why = f"the ladle nearly empty ({held[k] / 1e3:.1f} t left)"
    else:
        why = "a rate too high for the lip"
    return [f"the planned rate falls {100 * short:.1f} % short of the target at {at - flow_start:.0f} s of "
            f"pouring: {why}"]


def tilt_back_pour(tables: LadleTables, c: float, plant: Plant, volume: float, theta: float,
                   dt: float) -> float:
    """m^3 that would still flow from ``volume`` held at ``theta`` if the ladle were tilted back
    from now at the drives' pace."""
    shadow = FlowModel(tables, c, volume, plant.ladle.lip_radius, plant.gravity, start_tilt=theta)
    t = 0.0
    while True:
        held = shadow.state.volume
        if theta <= 0.0 or held <= tables.lookup(theta)[0]:
            return volume - held
        theta = max(0.0, theta - tilt_step(theta, 0.0, dt, plant))
        t += dt
        shadow.step(t, theta)


def _rate_short(time: FloatArray, wanted: FloatArray, rates: FloatArray,
                steady: tuple[float, float]) -> tuple[float, float] | None:
    """(when, by what share of the target) the steady part's planned rate falls shortest of the
    target, if by more than RATE_TOLERANCE."""
    # from the second step on: a step's rate is its mean, the target's value is its end's
    inside = np.flatnonzero((time > steady[0] + STEP + 1e-9) & (time <= steady[1]) & (wanted > 0.0))
    if inside.size == 0:
        return None
    short = (wanted[inside] - rates[inside]) / wanted[inside]
    k = int(np.argmax(short))
    return (float(time[inside[k]]), float(short[k])) if short[k] > RATE_TOLERANCE else None


def rms_rate_error_percent(time: FloatArray, rate: FloatArray, target: FlowTarget, flow_start: float,
                           steady: tuple[float, float]) -> float:
    """RMS of (rate - target) over the steady span, % of the target's mean there."""
    inside = (time > steady[0]) & (time <= steady[1])
    if not np.any(inside):
        return math.nan
    want = np.array([target.at(t - flow_start) for t in time[inside]])
    return float(100.0 * np.sqrt(np.mean((rate[inside] - want) ** 2)) / np.mean(want))
