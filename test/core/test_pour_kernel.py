"""The compiled pour (core.pour_kernel) takes core.flow.pour_step's steps; the batch comparison
(compare_curves) follows the streaming WeightComparator's rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.comparison import WeightComparator, compare_curves
from ladle_twin_ros.core.flow import pour_step
from ladle_twin_ros.core.ladle_geometry import LadleGeometry, LadleTables
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.pour import angle_grid, clean_angle_samples, pour_along
from ladle_twin_ros.core.validation import InputError


def _python_pour(tables: LadleTables, time: np.ndarray, tilt: np.ndarray, c: float, plant: Plant) -> np.ndarray:
    """The volume held along the grid by the Python steps the streaming flow takes."""
    at, mid = tables.sections(tilt), tables.sections(0.5 * (tilt[:-1] + tilt[1:]))
    sqrt_2g = math.sqrt(2.0 * plant.gravity)
    volume = [plant.hm_mass / plant.hm_density]
    for k, dt in enumerate(np.diff(time).tolist()):
        v = volume[-1]
        volume.append(v - pour_step(tables, v, dt, at[k], mid[k], at[k + 1][0], c, plant.ladle.lip_radius,
                                    sqrt_2g))
    return np.array(volume)


# a pour to the crane's last tilt: past the empty angle (84.7 deg), where the head bound holds
# (it needs the tables' rows of depths), and a back-tilt mid-pour (the volume limit)
TRAJECTORIES = {
    "to the last tilt": ([0, 60, 400, 520, 600], [0, 25, 70, 85, 95]),
    "tilted back slowly mid-pour": ([0, 60, 200, 400, 600], [0, 30, 55, 40, 75]),
}


@pytest.mark.parametrize("name", TRAJECTORIES)
@pytest.mark.parametrize("c", [0.05, 0.32, 1.0])
def test_the_compiled_pour_takes_the_python_steps(plant: Plant, name: str, c: float) -> None:
    knots_t, knots_deg = TRAJECTORIES[name]
    t = np.arange(0.0, knots_t[-1] + 0.1, 2.0)
    samples = clean_angle_samples(t, np.radians(np.interp(t, knots_t, knots_deg)), plant.crane.min_tilt,
                                  plant.crane.max_tilt)
    def fresh() -> LadleTables:  # no row of depths computed yet
        return LadleGeometry(plant.ladle).tables(plant.crane.min_tilt, plant.crane.max_tilt, math.radians(0.1))

    tables = fresh()
    grid = angle_grid(tables, samples, 0.05)
    compiled = pour_along(tables, grid, c, plant.hm_mass, plant.hm_density, plant.ladle.lip_radius,
                          plant.gravity)
    if name == "to the last tilt":  # the kernel stopped at each row of depths it met, and went on
        assert tables.row_known.sum() > 10
    reference = _python_pour(fresh(), grid.time, grid.tilt, c, plant) * plant.hm_density
    np.testing.assert_allclose(compiled.hm_mass, reference, rtol=1e-12, atol=1e-6)
    assert compiled.hm_mass[-1] < plant.hm_mass * 0.9  # it poured


def _streamed(cells_t: np.ndarray, measured: np.ndarray, twin_t: np.ndarray, twin: np.ndarray,
              initial: float, empty: float) -> tuple[float, float, int]:
    comp = WeightComparator(initial, empty)
    inside = (cells_t >= twin_t[0]) & (cells_t <= twin_t[-1])
    last = None
    for meas, sim in zip(measured[inside], np.interp(cells_t[inside], twin_t, twin), strict=True):
        last = comp.update(float(meas), float(sim))
    assert last is not None and last.pouring_started
    return last.mean_error_percent, last.mean_error_percent_first75, last.sample_count


@pytest.mark.parametrize("case", ["pour", "pours from the first sample", "never down to a quarter",
                                  "a quarter left at the pour's start", "curve shorter than the cells"])
def test_compare_curves_is_the_streaming_comparator(case: str) -> None:
    rng = np.random.default_rng(7)
    initial, empty = 300e3, 138.6e3
    cells_t = np.sort(rng.uniform(0.0, 300.0, 2000))
    hm = np.interp(cells_t, [0.0, 40.0, 250.0, 300.0], [initial, initial, 5e3, 5e3])
    if case == "pours from the first sample":
        hm = np.interp(cells_t, [0.0, 250.0], [0.9 * initial, 5e3])
    elif case == "never down to a quarter":
        hm = np.interp(cells_t, [0.0, 40.0, 300.0], [initial, initial, 0.3 * initial])
    elif case == "a quarter left at the pour's start":
        hm = np.interp(cells_t, [0.0, 40.0, 41.0, 300.0], [initial, initial, 0.2 * initial, 0.1 * initial])
    measured = hm + rng.normal(0.0, 300.0, hm.size)
    twin_t = np.linspace(10.0 if case == "curve shorter than the cells" else 0.0, 300.0, 3001)
    twin = np.maximum(np.interp(twin_t, cells_t, hm) + 2e3 * np.sin(twin_t / 30.0), 0.0)
    batch = compare_curves(cells_t, measured, twin_t, twin, initial, empty, 0.3)
    mean, first75, n = _streamed(cells_t, measured, twin_t, twin, initial, empty)
    assert batch.samples == n
    assert batch.error_percent == pytest.approx(mean, rel=1e-12)
    if math.isnan(first75):
        assert math.isnan(batch.error_percent_first75)
    else:
        assert batch.error_percent_first75 == pytest.approx(first75, rel=1e-12)


def test_compare_curves_refuses_what_the_comparator_refuses() -> None:
    t = np.linspace(0.0, 100.0, 101)
    falling = np.linspace(300e3, 0.0, 101)
    with pytest.raises(InputError, match="finite"):
        compare_curves(t, np.where(t == 50.0, np.nan, falling), t, falling, 300e3, 138.6e3, 0.3)
    with pytest.raises(InputError, match="gross mass"):
        compare_curves(t, falling - 200e3, t, falling, 300e3, 138.6e3, 0.3)
    with pytest.raises(InputError, match="never falls"):
        compare_curves(t, np.full(101, 300e3), t, falling, 300e3, 138.6e3, 0.3)
