"""Online estimate of the flow resistance coefficient c while the ladle pours, and what comes
next: an extended Kalman filter on the state [V, c] (the liquid held, m^3, and c), optionally
with a tilt offset delta (the measured tilt's bias: a ladle that does not hang at 0 deg, a
camera's error; paper Sect. 5).

Why a Kalman filter and not a refit of the angle-driven pour over a sliding window: the refit
costs tens of ms per sample (a pour simulation per trial c), the filter a few propagations of
one load cell interval. The model is the twin's own: dV/dt = -q (Eq. 12) with q from the head
of the liquid above the lip (Eq. 11, 14, 15) at the measured tilt (+ delta). The load cells
measure V (y = m / rho); how much liquid stands above the lip for the outflow that the tilt
forces (q grows as c h^1.5) tells c. c is a random walk (``c_drift``): a slow change within a
pour (skull or slag on the lip) is followed, not averaged away. c is observable only while
liquid stands above the lip; before the pour it keeps its prior. The flow starting angle pins
delta (the liquid reaches the lip at V_lad(theta + delta) = V).

Load cells are taken in stamp order and used once the tilt is known past their stamp (the
tilt is interpolated between its samples, as the twin does); NaN and stamps going backwards are
refused. Sway at the crane's pendulum period is load cell noise here (``cell_sigma`` covers it).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ladle_twin_ros.core.charges import Charge, ChargeLimits, ChargeTracker
from ladle_twin_ros.core.flow import pour_step
from ladle_twin_ros.core.ladle_geometry import LadleTables, charge_capacity
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, flow_coefficient, positive

C_MIN, C_MAX = 0.02, 1.0
TILTS_WITHOUT_LADLE = 60.0  # s of tilt samples kept while no ladle is hooked (the next one's start)


@dataclass(frozen=True)
class EstimatorSettings:
    c0: float = 0.32  # the prior: the plant's c
    c_sigma0: float = 0.1
    c_drift: float = 0.002  # 1/sqrt(s): how fast c may wander (random walk; 0.02 in 100 s)
    volume_noise: float = 0.003  # m^3/sqrt(s): what the flow model misses
    # kg: load cell noise and sway, taken as white (tuned on the synthetic charges, docs/estimation.md)
    cell_sigma: float = 2500.0
    initial_sigma: float = 500.0  # kg: the weighing's uncertainty
    offset: bool = False  # estimate a tilt offset too
    offset_sigma0: float = math.radians(2.0)
    step: float = 0.05  # s, the propagation's integration step

    def __post_init__(self) -> None:
        flow_coefficient("c0", self.c0)
        for name in ("c_sigma0", "c_drift", "volume_noise", "cell_sigma", "initial_sigma", "offset_sigma0",
                     "step"):
            positive(name, getattr(self, name))


@dataclass(frozen=True)
class FlowPrediction:
    time: float
    hm_in_10s: float  # kg held 10 s on, the tilt going on at its current rate
    hm_in_30s: float
    time_to_empty: float  # s until 1 % of the charge is left at the current tilt rate (inf: never)
    final_poured_if_stopped: float  # kg poured in all if the tilt stops now


@dataclass(frozen=True)
class FlowEstimate:
    time: float  # s, the load cell stamp it is for
    c: float
    c_sigma: float
    tilt_offset: float  # rad (0 unless estimated)
    tilt_offset_sigma: float
    hm_mass: float  # kg held, as the filter sees it
    poured_fraction: float  # of the weighed charge
    pouring: bool  # liquid stands above the lip
    prediction: FlowPrediction | None = None  # made with this estimate (every predict_every-th)


class FlowEstimator:
    def __init__(self, tables: LadleTables, initial_hm_mass: float, density: float, lip_radius: float,
                 gravity: float, tilt_min: float, tilt_max: float,
                 settings: EstimatorSettings = EstimatorSettings(), predict_every: int = 0) -> None:
        """``predict_every``: every n-th estimate carries a prediction made from it (0: none)."""
        if predict_every < 0:
            raise InputError(f"predict_every must be >= 0, got {predict_every!r}")
        self.predict_every = predict_every
        self.count = 0  # estimates made
        self.tables, self.lip, self.settings = tables, lip_radius, settings
        self.rho = positive("density", density)
        self.sqrt_2g = math.sqrt(2.0 * positive("gravity", gravity))
        self.tilt_min, self.tilt_max = tilt_min, tilt_max
        self.initial = positive("initial_hm_mass", initial_hm_mass)
        s = settings
        n = 3 if s.offset else 2
        self.x = np.array([self.initial / density, s.c0, 0.0][:n])
        self.P = np.diag([(s.initial_sigma / density) ** 2, s.c_sigma0 ** 2, s.offset_sigma0 ** 2][:n])
        self.time: float | None = None
        self._tilt_t: list[float] = []
        self._tilt: list[float] = []
        self._cells: deque[tuple[float, float]] = deque()  # waiting for the tilt past their stamp
        self._last_cell = -math.inf
        self.refused: dict[str, int] = {}
        self.pouring = False

    # --- inputs ---------------------------------------------------------------------------
    def add_tilt(self, time: float, tilt: float) -> list[FlowEstimate]:
        """A tilt sample (rad); returns the estimates of the load cells it released."""
        if not (math.isfinite(time) and math.isfinite(tilt)):
            return self._refuse("non_finite_tilt")
        if self._tilt_t and time <= self._tilt_t[-1]:
            return self._refuse("tilt_time_backwards")
        self._tilt_t.append(time)
        self._tilt.append(min(max(tilt, self.tilt_min), self.tilt_max))
        return self._drain()

    def add_cells(self, time: float, hm_mass: float) -> list[FlowEstimate]:
        """A load cell sample (the HM it weighs, kg); its estimate once the tilt is known past it."""
        if not (math.isfinite(time) and math.isfinite(hm_mass)):
            return self._refuse("non_finite_cells")
        if time <= self._last_cell:
            return self._refuse("cells_time_backwards")
        self._last_cell = time
        self._cells.append((time, hm_mass))
        return self._drain()

    @property
    def waiting(self) -> bool:
        """Load cell samples wait for the tilt to reach their stamp."""
        return bool(self._cells)

    def _refuse(self, kind: str) -> list[FlowEstimate]:
        self.refused[kind] = self.refused.get(kind, 0) + 1
        return []

    def _drain(self) -> list[FlowEstimate]:
        out = []
        while self._cells and self._tilt_t and self._cells[0][0] <= self._tilt_t[-1]:
            t, m = self._cells.popleft()
            if t < self._tilt_t[0]:
                continue  # before the first tilt: nothing to propagate with
            out.append(self._update(t, m))
        return out

    # --- the filter ---------------------------------------------------------------------
    def _tilt_at(self, t: float) -> float:
        k = bisect.bisect_right(self._tilt_t, t)
        if k <= 0:
            return self._tilt[0]
        if k >= len(self._tilt_t):
            return self._tilt[-1]
        t0, t1 = self._tilt_t[k - 1], self._tilt_t[k]
        return self._tilt[k - 1] + (self._tilt[k] - self._tilt[k - 1]) * (t - t0) / (t1 - t0)

    def _propagate(self, v: float, c: float, offset: float, t0: float, t1: float) -> float:
        n = max(1, math.ceil((t1 - t0) / self.settings.step - 1e-9))
        dt = (t1 - t0) / n
        tables, clamp = self.tables, self._clamp
        lookup, section = tables.lookup, tables.section
        a = clamp(self._tilt_at(t0) + offset)
        for k in range(n):
            tb = t0 + (k + 1) * dt
            b = clamp(self._tilt_at(tb) + offset)
            v -= pour_step(tables, v, dt, section(a), section(0.5 * (a + b)), lookup(b)[0], c,
                           self.lip, self.sqrt_2g)
            a = b
        return v

    def _clamp(self, tilt: float) -> float:
        return min(max(tilt, self.tables.theta_min), self.tables.theta_max)

    def _update(self, t: float, hm_mass: float) -> FlowEstimate:
        s = self.settings
        x, P = self.x, self.P
        n = x.size
        offset = float(x[2]) if n == 3 else 0.0
        if self.time is not None and t > self.time:
            dt = t - self.time
            v, c = float(x[0]), float(x[1])
            v1 = self._propagate(v, c, offset, self.time, t)
            F = np.eye(n)
            eps = (1e-4, 1e-4, 1e-5)
            for j in range(n):
                args = [v, c, offset]
                args[j] += eps[j]
                F[0, j] = (self._propagate(args[0], args[1], args[2], self.time, t) - v1) / eps[j]
            self.pouring = F[0, 1] != 0.0  # c moves V only while liquid stands above the lip
            q = np.zeros(n)
            q[0] = s.volume_noise ** 2 * dt
            if self.pouring:
                q[1] = s.c_drift ** 2 * dt
            x = np.array([v1, c, offset][:n])
            P = F @ P @ F.T + np.diag(q)
        # y = rho V: the load cells weigh the liquid held
        r = (s.cell_sigma / self.rho) ** 2
        innovation = hm_mass / self.rho - x[0]
        gain = P[:, 0] / (P[0, 0] + r)
        x = x + gain * innovation
        P = P - np.outer(gain, P[0, :])
        P = 0.5 * (P + P.T)
        x[1] = min(max(x[1], C_MIN), C_MAX)
        x[0] = max(x[0], 0.0)
        self.x, self.P, self.time = x, P, t
        self.count += 1
        estimate = self.estimate()
        if self.predict_every and self.count % self.predict_every == 0:
            return dataclasses.replace(estimate, prediction=self.predict())
        return estimate

    def estimate(self) -> FlowEstimate:
        if self.time is None:
            raise InputError("no estimate before the first load cell sample past a tilt sample")
        x, P = self.x, self.P
        n = x.size
        held = float(x[0]) * self.rho
        return FlowEstimate(self.time, float(x[1]), math.sqrt(max(P[1, 1], 0.0)),
                            float(x[2]) if n == 3 else 0.0, math.sqrt(max(P[2, 2], 0.0)) if n == 3 else 0.0,
                            held, 1.0 - held / self.initial, self.pouring)

    # --- what comes next --------------------------------------------------------------------
    def tilt_rate(self, at: float, span: float = 20.0) -> float:
        """rad/s: the slope (least squares) of the tilt over the ``span`` s up to ``at``: the
        samples in it and the tilt interpolated at ``at``. Samples after ``at`` are not used,
        so the rate does not depend on how far the tilt ran ahead of the load cells."""
        lo, hi = bisect.bisect_left(self._tilt_t, at - span), bisect.bisect_right(self._tilt_t, at)
        t = np.array([*self._tilt_t[lo:hi], at])
        a = np.array([*self._tilt[lo:hi], self._tilt_at(at)])
        if t.size < 2 or t[-1] - t[0] <= 0.0:
            return 0.0
        return float(np.polyfit(t - at, a, 1)[0])

    def predict(self, horizon: float = 300.0, step: float = 0.2, rate_span: float = 20.0) -> FlowPrediction:
        """From the newest estimate, the tilt going on at its current rate (up to the ladle's
        maximum): the HM held 10 s and 30 s on, the time until 1 % of the charge is left; and the
        HM poured in all if the tilt stopped now (what stands above the lip runs out)."""
        return self.predict_at(self.estimate(), horizon, step, rate_span)

    def predict_at(self, est: FlowEstimate, horizon: float = 300.0, step: float = 0.2,
                   rate_span: float = 20.0) -> FlowPrediction:
        """:meth:`predict` from ``est``, the newest estimate (a batch of them released at once:
        each is predicted from before the next was made, as the newest only is the state)."""
        offset = est.tilt_offset
        rate = self.tilt_rate(est.time, rate_span)
        t0 = est.time
        tilt0 = self._tilt_at(t0)
        v, c = float(self.x[0]), est.c
        tables, clamp = self.tables, self._clamp
        lookup, section = tables.lookup, tables.section
        held: dict[float, float] = {}
        empty_at = math.inf
        left = 0.01 * self.initial / self.rho
        n = math.ceil(horizon / step)
        a = clamp(tilt0 + offset)
        for k in range(1, n + 1):
            t = k * step
            tilt = min(max(tilt0 + rate * t, self.tilt_min), self.tilt_max)
            b = clamp(tilt + offset)
            v -= pour_step(tables, v, step, section(a), section(0.5 * (a + b)), lookup(b)[0], c, self.lip,
                           self.sqrt_2g)
            a = b
            for mark in (10.0, 30.0):
                if mark not in held and t >= mark - 1e-9:
                    held[mark] = v * self.rho
            if v <= left:
                empty_at = t
                break
            if t >= 30.0 and (rate <= 0.0 or tilt >= self.tilt_max) and v - lookup(b)[0] <= 1e-9:
                break  # the tilt no longer rises and nothing stands above the lip: it stays
        for mark in (10.0, 30.0):
            held.setdefault(mark, v * self.rho)
        capacity = lookup(clamp(tilt0 + offset))[0]
        final = self.initial - min(float(self.x[0]), capacity) * self.rho
        return FlowPrediction(t0, held[10.0], held[30.0], empty_at, final)


@dataclass(frozen=True)
class EstimatorOutput:
    charge_id: int
    initial_hm_mass: float  # kg, the charge as weighed
    estimate: FlowEstimate


class ShiftEstimator:
    """A :class:`FlowEstimator` for each charge of the crane's day in turn: a
    :class:`~ladle_twin_ros.core.charges.ChargeTracker` of its own over the same samples and
    limits as the flow node's weighs each new ladle; the ladle's samples since it was hooked are
    kept until then and fed first (by stamp), later ones as they come. What it gives depends on
    the samples only, not on how the two streams interleave: a live node and an offline replay
    of the same samples give the same estimates."""

    def __init__(self, tables: LadleTables, plant: Plant, limits: ChargeLimits,
                 settings: EstimatorSettings = EstimatorSettings(), predict_every: int = 5) -> None:
        self.tables, self.plant, self.settings, self.predict_every = tables, plant, settings, predict_every
        self.tracker = ChargeTracker(plant.ladle.empty_mass, charge_capacity(plant), limits)
        self.charge: Charge | None = None
        self.estimator: FlowEstimator | None = None
        # tilts since the current ladle was hooked (the next ladle's may run ahead of its load
        # cells), or of the last TILTS_WITHOUT_LADLE s between ladles; load cells until weighed
        self._tilts: list[tuple[float, float]] = []
        self._cells: list[tuple[float, float]] = []
        # a charge that ended with load cells still waiting for their tilt (the tilt lags)
        self._closing: list[tuple[Charge, FlowEstimator]] = []

    def add_tilt(self, time: float, tilt: float) -> list[EstimatorOutput]:
        self.tracker.add_tilt(time, tilt)
        if math.isfinite(time) and math.isfinite(tilt):
            self._tilts.append((time, tilt))
        if self.charge is None:
            newest = max(t for t, _ in self._tilts) if self._tilts else time
            self._tilts = [p for p in self._tilts if p[0] >= newest - TILTS_WITHOUT_LADLE]
        out = []
        for charge, est in self._closing:
            out += self._outputs(est.add_tilt(time, tilt), charge)
        self._closing = [(c, e) for c, e in self._closing if e.waiting]
        if self.estimator is not None:
            out += self._outputs(self.estimator.add_tilt(time, tilt))
        return out

    def add_cells(self, time: float, hm_mass: float) -> list[EstimatorOutput]:
        self.tracker.add_cells(time, hm_mass)
        charge = self.tracker.current
        if charge is not self.charge:  # a new ladle (or none): its own estimator, once weighed
            if self.charge is not None and self.estimator is not None and self.estimator.waiting:
                self._closing.append((self.charge, self.estimator))
            self.charge, self.estimator, self._cells = charge, None, []
            if charge is not None:
                self._tilts = [p for p in self._tilts if p[0] >= charge.hooked_at]
        if charge is None:
            return []
        if self.estimator is not None:
            return self._outputs(self.estimator.add_cells(time, hm_mass))
        self._cells.append((time, hm_mass))
        if charge.initial_hm_mass is None:
            return []
        crane, lad = self.plant.crane, self.plant.ladle
        self.estimator = est = FlowEstimator(
            self.tables, charge.initial_hm_mass, self.plant.hm_density, lad.lip_radius, self.plant.gravity,
            crane.min_tilt, crane.max_tilt, self.settings, self.predict_every)
        kept = sorted([(t, 0, a) for t, a in self._tilts] + [(t, 1, m) for t, m in self._cells])
        self._cells = []
        return self._outputs([e for t, kind, v in kept
                              for e in (est.add_tilt(t, v) if kind == 0 else est.add_cells(t, v))])

    def _outputs(self, estimates: list[FlowEstimate], charge: Charge | None = None) -> list[EstimatorOutput]:
        charge = charge or self.charge
        assert charge is not None and charge.initial_hm_mass is not None
        return [EstimatorOutput(charge.charge_id, charge.initial_hm_mass, e) for e in estimates]
