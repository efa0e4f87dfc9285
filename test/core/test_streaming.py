"""Streaming core objects the nodes use agree with the offline pipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.comparison import ChargeWeigher, TrailingComparator, compare_curves
from ladle_twin_ros.core.flow import AngleDrivenFlow
from ladle_twin_ros.core.ladle_geometry import LadleTables
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import clean_angle_samples, simulate_angle_pour
from ladle_twin_ros.io.stamps import split_stamp


def _flow(tables: LadleTables, plant: Plant) -> AngleDrivenFlow:
    return AngleDrivenFlow(tables, 0.32, plant.hm_mass / plant.hm_density, plant.ladle.lip_radius,
                           plant.gravity, plant.crane.min_tilt, plant.crane.max_tilt)


def test_angle_driven_flow_equals_offline(tables: LadleTables, plant: Plant) -> None:
    t = np.arange(0.0, 200.0, 2.0)
    th = np.radians(np.interp(t, [0, 20, 190], [0, 20, 85]))
    offline = simulate_angle_pour(tables, clean_angle_samples(t, th, -1.0, 2.0), 0.32, plant.hm_mass,
                                  plant.hm_density, plant.ladle.lip_radius, plant.gravity)
    flow = _flow(tables, plant)
    states = []
    for ti, thi in zip(t, th, strict=True):
        out, reason = flow.add_sample(float(ti), float(thi))
        assert reason == ""
        states += out
    times = np.array([s.time for s in states])
    held = np.array([s.volume for s in states]) * plant.hm_density
    np.testing.assert_allclose(times, offline.time, atol=1e-9)
    np.testing.assert_allclose(held, offline.hm_mass, atol=1e-6)


@pytest.mark.parametrize("origin", [0.0, 1_797_154_392.0])  # bag time, and a wall-clock (PLC) stamp
def test_angle_driven_flow_grid_on_nanosecond_stamps(tables: LadleTables, plant: Plant, origin: float) -> None:
    """25 Hz joint-state tilts through a whole pour, stamped as ROS stamps (whole ns): the flow
    integrates in its 0.01 s steps, no extra steps, and the same curve whatever the origin."""
    sec, nsec = split_stamp(origin)
    flow = _flow(tables, plant)
    states = []
    for k in range(7500):
        ns = round(k * 0.04 * 1e9) + (1 if k % 3 == 0 else -1 if k % 3 == 1 else 0)  # stamps 1 ns off the grid
        t = sec + (nsec + ns) * 1e-9
        out, reason = flow.add_sample(t, math.radians(min(85.0, 0.04 * k * 0.3)))
        assert reason == ""
        states += out
    times = np.array([s.time for s in states]) - origin
    assert len(states) == 1 + 4 * 7499  # one state per 0.01 s step, nothing in between
    assert np.max(np.diff(times)) < 0.01 + 1e-6
    np.testing.assert_allclose(times, np.arange(len(states)) * 0.01, atol=1e-6)
    held = np.array([s.volume for s in states]) * plant.hm_density
    assert held[-1] < 0.5 * held[0]  # it did pour
    reference = _flow(tables, plant)
    expected = [reference.add_sample(k * 0.04, math.radians(min(85.0, 0.04 * k * 0.3)))[0] for k in range(7500)]
    expected_held = np.array([s.volume for out in expected for s in out]) * plant.hm_density
    np.testing.assert_allclose(held, expected_held, atol=1.0)  # kg


def test_angle_driven_flow_refuses_bad_samples(tables: LadleTables, plant: Plant) -> None:
    flow = _flow(tables, plant)
    assert flow.add_sample(0.0, 0.0)[1] == ""
    assert flow.add_sample(2.0, math.nan) == ([], "non_finite")
    assert flow.add_sample(0.0, 0.1) == ([], "time_not_increasing")
    assert flow.add_sample(4.0, math.radians(170)) == ([], "tilt_out_of_range")
    out, reason = flow.add_sample(4.0, 0.1)
    assert reason == "" and out[-1].time == pytest.approx(4.0)


def test_trailing_comparator_is_order_independent() -> None:
    twin_t = np.arange(0.0, 100.1, 0.1)
    twin = np.maximum(300e3 - 3e3 * np.maximum(twin_t - 10, 0), 0.0)
    cells_t = np.arange(0.0, 100.0, 0.1) + 0.05
    cells = np.interp(cells_t, twin_t, twin) * 1.01
    expected = compare_curves(cells_t, cells, twin_t, twin, 300e3, 138.6e3, 0.3)

    def run(cells_first: bool) -> float:
        comp = TrailingComparator(138.6e3)
        last = None
        for k in range(twin_t.size):
            if cells_first and k < cells_t.size:
                comp.add_cell(float(cells_t[k]), float(cells[k]))
            for _, sample in comp.add_twin(float(twin_t[k]), float(twin[k]), 300e3):
                last = sample
            if not cells_first and k < cells_t.size:
                for _, sample in comp.add_cell(float(cells_t[k]), float(cells[k])):
                    last = sample
        assert last is not None
        return last.mean_error_percent

    assert run(True) == pytest.approx(expected.error_percent, rel=1e-9)
    assert run(False) == pytest.approx(expected.error_percent, rel=1e-9)


def test_weigher() -> None:
    w = ChargeWeigher(5.0)
    for t in np.arange(0.0, 5.01, 0.1):
        assert w.add(float(t), 1000.0 + (5.0 if t < 1 else 0.0)) is None
    assert w.add(5.1, 0.0) == 1000.0
    assert w.add(9.0, 3.0) == 1000.0


def test_weigher_refuses_what_cannot_be_a_charge_and_weighs_again() -> None:
    """A PLC serving zeros for its first seconds, then the full ladle: the first window is
    refused with its reason, the next one weighs the charge; the batch form (offline) agrees."""
    times = np.arange(0.0, 20.0, 0.1)
    measured = np.where(times < 6.0, 0.0, 330000.0)
    streaming = ChargeWeigher(5.0, capacity=340000.0)
    results = [streaming.add(float(t), float(m)) for t, m in zip(times, measured, strict=True)]
    assert streaming.result == 330000.0 and streaming.start == pytest.approx(5.1)
    assert len(streaming.refused) == 1 and "weighed 0.0 t" in streaming.refused[0]
    assert results.index(330000.0) == 102  # closed by the first sample past 5.1 + 5 s
    assert ChargeWeigher(5.0, capacity=340000.0).weigh(times, measured) == 330000.0
    with pytest.raises(ValueError, match="outside the \\(0, 340\\] t"):
        ChargeWeigher(5.0, capacity=340000.0).weigh(times, measured * 2.0)
    # the end of the data closes the last window offline
    assert ChargeWeigher(5.0).weigh(times[:30], measured[:30] + 1.0) == 1.0


def test_trailing_comparator_restored_from_a_snapshot_goes_on_as_if_never_stopped() -> None:
    """A comparator restarted mid-pour (snapshot -> JSON -> restore, then the twin's kept
    history again, as its transient-local twin/pour gives a restarted node) gives the same running
    means as one that ran through, the samples waiting for the twin included."""
    import json

    twin_t = np.arange(0.0, 100.1, 0.1)
    twin = np.maximum(300e3 - 3e3 * np.maximum(twin_t - 10, 0), 0.0)
    cells_t = np.arange(0.0, 100.0, 0.1) + 0.05
    cells = np.interp(cells_t, twin_t, twin) * 1.01

    def feed(comp: TrailingComparator, ks: range) -> list[float]:
        out = []
        for k in ks:
            out += [s.mean_error_percent for _, s in comp.add_cell(float(cells_t[k]), float(cells[k]))]
            if k % 3 == 0:  # the twin trails: it answers every third sample
                out += [s.mean_error_percent for _, s in comp.add_twin(float(twin_t[k]), float(twin[k]), 300e3)]
        return out

    through = TrailingComparator(138.6e3)
    expected = feed(through, range(cells_t.size))
    first = TrailingComparator(138.6e3)
    before = feed(first, range(500))
    snapshot = json.loads(json.dumps(first.snapshot()))
    assert snapshot["cells"], "samples waiting for the twin are part of the snapshot"
    second = TrailingComparator(138.6e3)
    second.restore(snapshot)
    for k in range(0, 500, 3):  # the kept history comes first; it compares what was waiting
        before += [s.mean_error_percent for _, s in second.add_twin(float(twin_t[k]), float(twin[k]), 300e3)]
    after = feed(second, range(500, cells_t.size))
    np.testing.assert_allclose(np.array(before + after), np.array(expected), rtol=1e-12, equal_nan=True)


def test_the_next_ladles_samples_wait_for_the_next_charge() -> None:
    """The twin trails the load cells past a splice (a loaded machine): the new ladle's samples
    come while the twin still sends the last charge, which covers their stamps. Kept for the next
    charge, they are never compared with the last one's twin."""
    comp = TrailingComparator(138.6e3)
    for k in range(50):  # the last charge: 1 % off, its twin covering 0 .. 4.9 s
        comp.add_twin(0.1 * k, 100e3, 300e3)
    (_, first), = comp.add_cell(1.0, 101e3)
    new_ladle = comp.add_cell(4.0, 330e3, next_charge=True)  # a full ladle, stamped within the twin
    assert new_ladle == [] and first.sample_count == 1
    assert comp.snapshot() is not None and comp.snapshot()["next"] == [(4.0, 330e3)]  # type: ignore[index]
    nxt = comp.next_charge()
    got = nxt.add_twin(4.0, 333e3, 330e3)  # the next charge's twin covers it: compared now
    assert [(t, s.measured_hm, s.simulated_hm) for t, s in got] == [(4.0, 330e3, 333e3)]
