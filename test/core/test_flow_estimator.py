"""The online estimate of c (core.flow_estimator, pipeline.estimate_charge) on synthetic pours
with a known c: constant away from the plant's 0.32, drifting within the pour, with noise and
sway (the generator's), NaN, a 10 s gap, stamps out of order, a tilt offset."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ladle_twin_ros.core.charges import charge_limits
from ladle_twin_ros.core.flow_estimator import (
    EstimatorOutput,
    EstimatorSettings,
    FlowEstimate,
    FlowEstimator,
    ShiftEstimator,
)
from ladle_twin_ros.core.ladle_geometry import tables_for
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.io.charge import ChargeRecord, read_charge
from ladle_twin_ros.offline.pipeline import estimate_charge, initial_hm, replay_angle
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.params import DEFAULTS

KNOTS = ((0, 10, 35, 200), (0, 0, 19, 88))


def _record(tmp_path: Path, plant: Plant, c: float, c_end: float | None = None, seed: int = 5) -> ChargeRecord:
    spec = ChargeSpec(f"est_{seed}", seed, c, 328000.0, *KNOTS, c_end=c_end)
    return read_charge(write_charge(spec, plant, tmp_path))


def _true_c(c: float, c_end: float | None, t: float) -> float:
    return c if c_end is None else c + (c_end - c) * t / KNOTS[0][-1]


@pytest.mark.parametrize("c", [0.22, 0.42])
def test_c_away_from_the_plants_is_found_and_the_adaptive_twin_halves_the_error(
        tmp_path: Path, plant: Plant, c: float) -> None:
    rec = _record(tmp_path, plant, c)
    result = estimate_charge(rec, plant)
    assert abs(result.c_estimate_at[0.25] - c) <= 0.05
    assert abs(result.c_estimate_at[0.5] - c) <= 0.03 and abs(result.c_estimate_at[0.75] - c) <= 0.03
    last = result.estimates[-1]
    assert 0.0 < last.c_sigma < 0.05 and last.poured_fraction > 0.95
    fixed = replay_angle(rec, plant, 0.32)
    assert result.adaptive.error.error_percent <= 0.5 * fixed.error.error_percent
    assert result.prediction_error_percent_30s < 1.5


def test_a_drifting_c_is_followed(tmp_path: Path, plant: Plant) -> None:
    """c from 0.25 to 0.40 over the pour (a lip fouling): the estimate follows the change, within
    0.03 of the c of that moment once the pour is under way."""
    rec = _record(tmp_path, plant, 0.25, 0.40, seed=6)
    result = estimate_charge(rec, plant)
    poured = [e for e in result.estimates if 0.3 < e.poured_fraction < 0.9]
    worst = max(abs(e.c - _true_c(0.25, 0.40, e.time)) for e in poured)
    assert worst <= 0.03, worst
    assert result.estimates[-1].c > 0.33  # not the average of the pour


def _feed(est: FlowEstimator, rec: ChargeRecord, plant: Plant,
          cells: list[tuple[float, float]] | None = None) -> list[FlowEstimate]:
    """Tilts and load cells as they arrive: by stamp, but each load cell sample in its list's
    order (one stamped out of order arrives where the list has it)."""
    measured = rec.measured_hm(plant)
    pairs = cells if cells is not None else list(zip(rec.cells_time.tolist(), measured.tolist(), strict=True))
    arrival = np.maximum.accumulate([t for t, _ in pairs]).tolist()
    events = sorted([(t, 0, t, a) for t, a in zip(rec.angle_time.tolist(), rec.angle.tolist(), strict=True)]
                    + [(at, 1, t, m) for at, (t, m) in zip(arrival, pairs, strict=True)], key=lambda e: (e[0], e[1]))
    out = []
    for _, kind, t, value in events:
        out += est.add_tilt(t, value) if kind == 0 else est.add_cells(t, value)
    return out


def _estimator(rec: ChargeRecord, plant: Plant, **settings: object) -> FlowEstimator:
    m0 = initial_hm(rec, plant, DEFAULTS.flow_node)
    return FlowEstimator(tables_for(plant), m0, plant.hm_density, plant.ladle.lip_radius, plant.gravity,
                         plant.crane.min_tilt, plant.crane.max_tilt, EstimatorSettings(**settings))  # type: ignore[arg-type]


def test_nan_a_gap_and_stamps_out_of_order_are_refused_not_used(tmp_path: Path, plant: Plant) -> None:
    rec = _record(tmp_path, plant, 0.38, seed=7)
    pairs = list(zip(rec.cells_time.tolist(), rec.measured_hm(plant).tolist(), strict=True))
    kept = [(t, m) for t, m in pairs if not 100.0 <= t < 110.0]  # 10 s without load cells mid-pour
    nan = (kept[500][0] + 0.01, math.nan)
    late = (kept[899][0] - 5.03, 1e5)  # 5 s late, between two samples
    broken = [*kept[:501], nan, *kept[501:900], late, *kept[900:]]
    est = _estimator(rec, plant)
    out = _feed(est, rec, plant, broken)
    assert est.refused == {"non_finite_cells": 1, "cells_time_backwards": 1}
    assert not any(100.0 <= e.time < 110.0 for e in out)
    assert all(math.isfinite(e.c) for e in out)
    assert abs(out[-1].c - 0.38) <= 0.03


def test_an_uncorrected_tilt_offset_biases_c_and_estimating_it_removes_that(tmp_path: Path, plant: Plant) -> None:
    """The video angle reads 1.5 deg high: with the offset fixed at 0 the estimate of c is far
    off; with the offset estimated (pinned by where the flow starts) c is back within 0.05."""
    rec = _record(tmp_path, plant, 0.30, seed=8)
    biased = dataclasses.replace(rec, angle=rec.angle + math.radians(1.5))
    plain = _feed(_estimator(biased, plant), biased, plant)
    assert abs(plain[-1].c - 0.30) > 0.06
    with_offset = _feed(_estimator(biased, plant, offset=True), biased, plant)
    assert abs(with_offset[-1].c - 0.30) <= 0.05
    assert math.degrees(with_offset[-1].tilt_offset) == pytest.approx(-1.5, abs=0.5)


def test_predictions_hold_when_the_tilt_stops(tmp_path: Path, plant: Plant) -> None:
    """Mid-pour, the tilt held from here on: nothing more than what stands above the lip runs
    out (the final poured mass, in closed form), and the ladle never empties."""
    rec = _record(tmp_path, plant, 0.32, seed=9)
    cut = rec.between(0.0, 120.0)
    est = _estimator(cut, plant)
    _feed(est, cut, plant)
    last_tilt, last_hm = float(cut.angle[-1]), float(cut.measured_hm(plant)[-1])
    for k in range(1, 21):  # 40 s more at that tilt; the load cells as they were
        est.add_tilt(120.0 + 2.0 * k, last_tilt)
        for j in range(20):
            est.add_cells(118.0 + 2.0 * k + 0.1 * j + 0.05, last_hm)
    assert est.tilt_rate(est.estimate().time) == pytest.approx(0.0, abs=1e-9)
    p = est.predict()
    capacity = tables_for(plant).lookup(last_tilt)[0]
    v = float(est.x[0])
    assert p.final_poured_if_stopped == pytest.approx(est.initial - min(v, capacity) * plant.hm_density)
    assert p.time_to_empty == math.inf
    assert p.hm_in_30s <= p.hm_in_10s <= est.estimate().hm_mass
    # what stands above the lip runs out ever slower (q ~ h^1.5), never below what the lip holds
    assert min(v, capacity) * plant.hm_density <= p.hm_in_30s < est.estimate().hm_mass


def test_the_estimates_depend_on_the_samples_not_on_how_the_streams_interleave(
        tmp_path: Path, plant: Plant) -> None:
    """As a node hears them: tilts running 30 s ahead of the load cells give the same estimates
    and predictions as the samples by stamp, and so do tilts 1.9 s behind (the video period) in
    the charge; a second ladle spliced in gets an estimator of its own, weighed anew. (Tilts
    lagging across a splice can move the new ladle's weighing window, as the flow node's: the
    same tracker.)"""
    first, second = _record(tmp_path, plant, 0.28, seed=10), _record(tmp_path, plant, 0.38, seed=11)
    offset = float(first.cells_time[-1]) + 0.1
    tilts = [(t, a) for t, a in zip(first.angle_time.tolist(), first.angle.tolist(), strict=True)]
    tilts += [(t + offset, a) for t, a in zip(second.angle_time.tolist(), second.angle.tolist(), strict=True)]
    cells = list(zip(first.cells_time.tolist(), first.measured_hm(plant).tolist(), strict=True))
    cells += [(t + offset, m) for t, m in zip(second.cells_time.tolist(), second.measured_hm(plant).tolist(),
                                              strict=True)]

    def run(lead: float, upto: float = math.inf) -> list[EstimatorOutput]:
        shift = ShiftEstimator(tables_for(plant), plant, charge_limits(plant, 5.0), predict_every=7)
        events = sorted([(t - lead, 0, t, a) for t, a in tilts if t < upto]
                        + [(t, 1, t, m) for t, m in cells if t < upto])
        out = []
        for _, kind, t, value in events:
            out += shift.add_tilt(t, value) if kind == 0 else shift.add_cells(t, value)
        return out

    by_stamp = run(0.0)
    assert run(30.0) == by_stamp
    assert run(-1.9, upto=offset) == run(0.0, upto=offset)
    assert sorted({o.charge_id for o in by_stamp}) == [1, 2]
    (w1,), (w2,) = ({o.initial_hm_mass for o in by_stamp if o.charge_id == k} for k in (1, 2))
    assert w1 == pytest.approx(328000.0, rel=0.01) and w2 == pytest.approx(328000.0, rel=0.01)
    last = {o.charge_id: o.estimate for o in by_stamp}
    assert abs(last[1].c - 0.28) <= 0.03 and abs(last[2].c - 0.38) <= 0.03
    assert any(o.estimate.prediction is not None for o in by_stamp)
