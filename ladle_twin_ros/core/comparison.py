"""Twin vs load cells: the HM mass error of the paper's Sect. 4.3 and Tables 3-4.

HM measured = main + aux load cells - (empty ladle + main hooks + aux hook).
The error of a sample is |measured - simulated| / measured * 100 on gross masses,
with the empty ladle included in both (as the paper's Table 3 states). Means run
from pour start (the measured HM first falls by ``start_drop`` of the charge) to
the end of the record; the "first 75 %" mean stops once 25 % of the charge remains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ladle_twin_ros.core.flow import STAMP_TOLERANCE
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, finite, non_negative, positive

FloatArray = NDArray[np.float64]


def load_cell_tare(plant: Plant) -> float:
    """kg the load cells weigh besides the hot metal: the empty ladle and both hooks."""
    return plant.ladle.empty_mass + plant.crane.main_hook_mass + plant.crane.aux_hook_mass


def measured_hm_mass(main_hoist_kg: float, aux_hoist_kg: float, plant: Plant) -> float:
    """Hot metal in the ladle from the two hoists' load cells (gross kg each)."""
    finite("main_hoist_kg", main_hoist_kg)
    finite("aux_hoist_kg", aux_hoist_kg)
    return main_hoist_kg + aux_hoist_kg - load_cell_tare(plant)


def weighed_hm_mass(main_hoist_kg: float, aux_hoist_kg: float, plant: Plant) -> float | None:
    """:func:`measured_hm_mass` of a load cell sample as it comes: None when a cell reads NaN/inf
    (a sample that weighs nothing, for the caller to report or skip)."""
    if not (math.isfinite(main_hoist_kg) and math.isfinite(aux_hoist_kg)):
        return None
    return measured_hm_mass(main_hoist_kg, aux_hoist_kg, plant)


def error_percent(measured_hm: float, simulated_hm: float, empty_ladle_mass: float) -> float:
    """|measured - simulated| / measured * 100, both gross (HM + empty ladle)."""
    gross = finite("measured_hm", measured_hm) + positive("empty_ladle_mass", empty_ladle_mass)
    if gross <= 0.0:
        raise InputError(f"measured gross mass must be > 0, got {gross}")
    return abs(measured_hm - finite("simulated_hm", simulated_hm)) / gross * 100.0


@dataclass(frozen=True)
class ComparisonSample:
    measured_hm: float
    simulated_hm: float
    error_percent: float
    mean_error_percent: float  # nan before pour start
    mean_error_percent_first75: float  # nan before pour start
    sample_count: int
    pouring_started: bool
    in_first75: bool


class WeightComparator:
    """Streaming comparator: one measured and one simulated HM mass per update."""

    def __init__(self, initial_hm_mass: float, empty_ladle_mass: float, start_drop: float = 0.02) -> None:
        self.initial = positive("initial_hm_mass", initial_hm_mass)
        self.empty = positive("empty_ladle_mass", empty_ladle_mass)
        if not 0.0 < start_drop < 0.5:
            raise InputError(f"start_drop must be in (0, 0.5), got {start_drop!r}")
        self.start_drop = start_drop
        self._sum = self._sum75 = 0.0
        self._n = self._n75 = 0
        self.started = False
        self.first75_done = False

    def snapshot(self) -> dict[str, Any]:
        """Its running means, for a restart (:meth:`restored`)."""
        return {"initial": self.initial, "sum": self._sum, "sum75": self._sum75, "n": self._n,
                "n75": self._n75, "started": self.started, "first75_done": self.first75_done}

    @classmethod
    def restored(cls, snapshot: dict[str, Any], empty_ladle_mass: float) -> WeightComparator:
        """A comparator going on with the running means of a :meth:`snapshot`."""
        c = cls(float(snapshot["initial"]), empty_ladle_mass)
        c._sum, c._sum75 = float(snapshot["sum"]), float(snapshot["sum75"])
        c._n, c._n75 = int(snapshot["n"]), int(snapshot["n75"])
        c.started, c.first75_done = bool(snapshot["started"]), bool(snapshot["first75_done"])
        return c

    def update(self, measured_hm: float, simulated_hm: float) -> ComparisonSample:
        err = error_percent(measured_hm, non_negative("simulated_hm", simulated_hm), self.empty)
        if not self.started and measured_hm < self.initial * (1.0 - self.start_drop):
            self.started = True
        if self.started:
            self._sum += err
            self._n += 1
            if not self.first75_done and measured_hm <= 0.25 * self.initial:
                self.first75_done = True
            if not self.first75_done:
                self._sum75 += err
                self._n75 += 1
        return ComparisonSample(
            measured_hm=measured_hm,
            simulated_hm=simulated_hm,
            error_percent=err,
            mean_error_percent=self._sum / self._n if self._n else math.nan,
            mean_error_percent_first75=self._sum75 / self._n75 if self._n75 else math.nan,
            sample_count=self._n,
            pouring_started=self.started,
            in_first75=self.started and not self.first75_done,
        )


@dataclass(frozen=True)
class ChargeError:
    """Table 3 style result of one charge at one c."""

    c: float
    error_percent: float  # mean over the pour
    error_percent_first75: float
    samples: int


def compare_curves(
    measured_time: FloatArray,
    measured_hm: FloatArray,
    sim_time: FloatArray,
    sim_hm: FloatArray,
    initial_hm_mass: float,
    empty_ladle_mass: float,
    c: float,
) -> ChargeError:
    """Batch form of :class:`WeightComparator` (its rules on whole arrays, tested equal): the
    simulated curve sampled at the measurements."""
    # the ends with a stamp's tolerance (core.flow.STAMP_TOLERANCE, absolute: one relative to a
    # wall-clock stamp of ~1.8e9 s would take in seconds of samples outside the curve, the lift
    # onto the hooks among them)
    tol = STAMP_TOLERANCE
    inside = (measured_time >= sim_time[0] - tol) & (measured_time <= sim_time[-1] + tol)
    if not np.any(inside):
        raise InputError("measured and simulated curves do not overlap in time")
    comp = WeightComparator(initial_hm_mass, empty_ladle_mass)  # its checks of the charge
    measured = measured_hm[inside]
    simulated = np.interp(measured_time[inside], sim_time, sim_hm)
    if not (np.all(np.isfinite(measured)) and np.all(np.isfinite(simulated))):
        raise InputError("measured_hm and simulated_hm must be finite")
    if np.any(simulated < 0.0):
        raise InputError(f"simulated_hm must be >= 0, got {float(simulated.min())}")
    gross = measured + comp.empty
    if np.any(gross <= 0.0):
        raise InputError(f"measured gross mass must be > 0, got {float(gross.min())}")
    falls = np.flatnonzero(measured < comp.initial * (1.0 - comp.start_drop))
    if not falls.size:
        raise InputError("the measured HM mass never falls: no pour in this record")
    start = int(falls[0])
    errors = np.abs(measured[start:] - simulated[start:]) / gross[start:] * 100.0
    # the first 75 %: up to the first sample from the pour's start with a quarter of the charge left
    quarter = np.flatnonzero(measured[start:] <= 0.25 * comp.initial)
    first75 = errors[:int(quarter[0])] if quarter.size else errors
    return ChargeError(c, float(np.mean(errors)), float(np.mean(first75)) if first75.size else math.nan,
                       int(errors.size))


def implausible_charge(weighed: float, capacity: float) -> str | None:
    """Why a weighed HM mass (kg) cannot be a charge of a ladle holding ``capacity`` kg, or None
    (e.g. a PLC that served zeros before its first reading, or load cells of another crane)."""
    if not 0.0 < weighed <= capacity:
        return (f"weighed {weighed / 1e3:.1f} t of hot metal, outside the (0, {capacity / 1e3:.0f}] t "
                "the ladle holds")
    return None


class ChargeWeigher:
    """The charge's HM mass from the load cells: the median over the first ``window`` s.

    A median that cannot be a charge of a ladle holding ``capacity`` kg
    (:func:`implausible_charge`), or a window that is not steady (its samples' 10-90 %
    spread above ``spread`` kg: the ladle still being lifted onto the hooks, counted in
    :attr:`unsteady`), is refused (an implausible one's reason kept in :attr:`refused`) and the
    weighing starts again from the sample that closed it: the rule of the live flow node and of
    the offline pipeline alike.
    """

    def __init__(self, window: float = 5.0, capacity: float = math.inf, spread: float = math.inf) -> None:
        self.window = positive("window", window)
        self.capacity = capacity
        self.spread = spread
        self._t0: float | None = None
        self._values: list[float] = []
        self.result: float | None = None
        self.refused: list[str] = []  # why each earlier window was not a charge
        self.unsteady = 0  # windows refused as not steady (a normal lift)
        self._unsteady_reason = ""

    @property
    def start(self) -> float | None:
        """Stamp of the first sample weighed (the time the weighed mass refers to), if any."""
        return self._t0

    def add(self, time: float, measured_hm: float) -> float | None:
        """Feed a sample; returns the weighed mass once a sample past the window arrives."""
        if self.result is not None:
            return self.result
        if self._t0 is None:
            self._t0 = time
        if time <= self._t0 + self.window:
            self._values.append(measured_hm)
        elif self._values:
            self._close()
            if self.result is None:  # refused: this sample opens the next window
                self._t0, self._values = time, [measured_hm]
        return self.result

    def _close(self) -> None:
        weighed = float(np.median(self._values))
        reason = implausible_charge(weighed, self.capacity)
        if reason is None and math.isfinite(self.spread):
            low, high = np.percentile(self._values, (10.0, 90.0))
            if high - low > self.spread:
                self.unsteady += 1
                self._unsteady_reason = (f"moved {(high - low) / 1e3:.1f} t (10-90 % spread), more than a "
                                         f"steady ladle's {self.spread / 1e3:.1f} t")
                return
        if reason is None:
            self.result = weighed
        else:
            self.refused.append(reason)

    def weigh(self, times: FloatArray, measured: FloatArray) -> float:
        """Batch form over a whole record (its last window closed by the end of the data);
        ValueError with the first refusal when no window is a charge."""
        if times.size == 0:
            raise InputError("no load cell samples to weigh the charge")
        for t, m in zip(times.tolist(), measured.tolist(), strict=True):
            weighed = self.add(t, m)
            if weighed is not None:
                return weighed
        self._close()
        if self.result is None:
            raise InputError(self.refused[0] if self.refused else self._unsteady_reason)
        return self.result


class TrailingComparator:
    """Compares load cells with a simulated HM curve that arrives later than they do.

    A load cell sample is compared as soon as the twin's output covers its stamp
    (at once if it already does, otherwise when the twin catches up), with the
    twin interpolated linearly at that stamp, as :func:`compare_curves` does
    offline. The result does not depend on which of the two streams arrives
    first. Samples older than the twin's first output are dropped, as offline.
    """

    HISTORY = 256  # twin points kept for samples that arrive after the twin covered them

    def __init__(self, empty_ladle_mass: float) -> None:
        self.empty = positive("empty_ladle_mass", empty_ladle_mass)
        self._cells: list[tuple[float, float]] = []
        self._next: list[tuple[float, float]] = []  # the next charge's, kept for it
        self._twin: list[tuple[float, float]] = []
        self.comparator: WeightComparator | None = None
        self.dropped_before_twin = 0

    def _simulated_at(self, t: float) -> float | None:
        twin = self._twin
        if not twin or t > twin[-1][0]:
            return None
        for k in range(len(twin) - 1, 0, -1):
            t0, m0 = twin[k - 1]
            t1, m1 = twin[k]
            if t0 <= t <= t1:
                return m0 if t1 <= t0 else m0 + (t - t0) / (t1 - t0) * (m1 - m0)
        return twin[0][1] if t == twin[0][0] else math.nan

    def _compare(self, t: float, meas: float) -> ComparisonSample | None:
        sim = self._simulated_at(t)
        if sim is None:
            return None
        assert self.comparator is not None
        if math.isnan(sim):  # older than the twin's first output (or its kept history)
            self.dropped_before_twin += 1
            return None
        return self.comparator.update(meas, sim)

    def add_cell(self, time: float, measured_hm: float,
                 next_charge: bool = False) -> list[tuple[float, ComparisonSample]]:
        """Queue a sample; compared at once if the twin already covers it. ``next_charge``: the
        sample is of a ladle after this charge's (its twin, trailing, still sends this one's):
        kept for :meth:`next_charge`, never compared with this charge's twin. Raises ValueError
        for a sample that cannot be compared (a gross mass <= 0: no ladle on these load cells)."""
        if not measured_hm + self.empty > 0.0:
            raise InputError(f"measured gross mass {measured_hm + self.empty:.0f} kg is not > 0")
        if next_charge:
            self._next.append((time, measured_hm))
            return []
        if self._twin:
            sample = self._compare(time, measured_hm)
            if sample is not None:
                return [(time, sample)]
            if time <= self._twin[-1][0]:
                return []
        self._cells.append((time, measured_hm))
        return []

    def add_twin(
        self, time: float, simulated_hm: float, initial_hm: float
    ) -> list[tuple[float, ComparisonSample]]:
        if self.comparator is None:
            self.comparator = WeightComparator(initial_hm, self.empty)
        self._twin.append((time, simulated_hm))
        del self._twin[:-self.HISTORY]
        out: list[tuple[float, ComparisonSample]] = []
        keep: list[tuple[float, float]] = []
        for t, meas in self._cells:
            if t > time:
                keep.append((t, meas))
                continue
            sample = self._compare(t, meas)
            if sample is not None:
                out.append((t, sample))
        self._cells = keep
        return out

    def next_charge(self) -> TrailingComparator:
        """A comparator for the next charge: fresh means; the load cells still waiting for this
        charge's twin (stamped after its last output) and those kept for it are the next charge's."""
        nxt = TrailingComparator(self.empty)
        nxt._cells = [*self._cells, *self._next]
        return nxt

    def snapshot(self) -> dict[str, Any] | None:
        """The running means and the samples waiting for the twin, for a restart (None before the
        twin's first output)."""
        if self.comparator is None:
            return None
        return {**self.comparator.snapshot(), "cells": list(self._cells), "next": list(self._next)}

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Go on with the running means of a :meth:`snapshot` (a node restarted mid-pour)."""
        self.comparator = WeightComparator.restored(snapshot, self.empty)
        self._cells = [(float(t), float(m)) for t, m in snapshot["cells"]]
        self._next = [(float(t), float(m)) for t, m in snapshot.get("next", [])]
