"""600 s angle-driven pour at a 10 ms step vs a bare numpy loop of the same length.

Prints both wall times and their ratio, measured in this run. Target (issue 3):
the whole pour well under 0.5 s, so a calibration of 5 charges x 9 values of c
takes seconds.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ladle_twin_ros.core.ladle_geometry import LadleGeometry
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.core.pour import clean_angle_samples, simulate_angle_pour

DT = 0.01
DURATION = 600.0


def _best_of(fn: object, repeats: int = 5) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    plant = load_plant()
    geometry = LadleGeometry(plant.ladle)
    start = time.perf_counter()
    tables = geometry.tables(plant.crane.min_tilt, plant.crane.max_tilt, math.radians(0.1))
    table_time = time.perf_counter() - start
    t = np.arange(0.0, DURATION + 2.0, 2.0)
    tilt = np.radians(np.interp(t, [0, 60, 500, 600], [0, 25, 85, 95]))
    samples = clean_angle_samples(t, tilt, plant.crane.min_tilt, plant.crane.max_tilt)
    steps = int(DURATION / DT)

    def pour() -> None:
        simulate_angle_pour(tables, samples, 0.32, plant.hm_mass, plant.hm_density,
                            plant.ladle.lip_radius, plant.gravity, dt=DT)

    values = np.linspace(0.0, 1.0, steps).tolist()

    def bare_loop() -> None:
        out = np.empty(steps)
        acc = 0.0
        for k in range(steps):
            acc += values[k] * DT
            out[k] = acc

    t_pour = _best_of(pour)
    t_bare = _best_of(bare_loop)
    print(f"tables (0.1 deg, {tables.capacity.size} tilts): {table_time * 1e3:.1f} ms (once per plant)")
    print(f"angle-driven pour, {DURATION:.0f} s at {DT * 1e3:.0f} ms ({steps} steps): {t_pour * 1e3:.1f} ms")
    print(f"bare numpy loop, same length: {t_bare * 1e3:.1f} ms")
    print(f"ratio pour / bare loop: {t_pour / t_bare:.1f}x")
    print(f"real-time factor of the pour: {DURATION / t_pour:.0f}x")
    print(f"calibration estimate, 5 charges x 9 c: {45 * t_pour:.1f} s")


if __name__ == "__main__":
    main()
