"""Pouring control tried on the twin: a planned pour through the PyBullet crane (hoist mode, the
default 1 ms step, friction), its flow against the target.

Open loop, the plan's c = the plant's c: a 2500 kg/s target (10 s ramp), 250 t of a 331.5 t
charge. Targets (issue 18): steady rate within 3 % RMS of the target, total within 0.5 %. Also
the same plan poured by a ladle whose c is 0.26 (the plan assumed 0.32): what an open loop
does when c is wrong. Closed loop (the pour controller, the online estimator of c fed by the
load cells with 300 kg of noise, the twin at c = 0.26 as the real crane, the controller starting
from 0.32): within 5 % RMS after 20 s of pouring, total within 1 %, never above the maximum
rate (3000 kg/s).

    python bench/bench_pour_control.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.core.pour_control import ControllerSettings, PourTarget
from ladle_twin_ros.core.pour_plan import FlowTarget
from ladle_twin_ros.offline.pour_trial import try_closed_loop, try_pour

CHARGE, RATE, TOTAL = 331500.0, 2500.0, 250000.0
RMS_TARGET, TOTAL_TARGET = 3.0, 0.5  # %


def main() -> None:
    plant = load_plant()
    target = FlowTarget(RATE, 10.0, TOTAL)
    with tempfile.TemporaryDirectory() as tmp:
        for name, c, plant_c in (("open loop, c right", 0.32, 0.32), ("open loop, plant c 0.26", 0.32, 0.26)):
            start = time.perf_counter()
            trial = try_pour(plant, CHARGE, c, target, Path(tmp) / name.replace(" ", "_").replace(",", ""),
                             plant_c=plant_c)
            wall = time.perf_counter() - start
            rms = trial.rms_rate_error_percent
            total = 100.0 * (trial.poured - TOTAL) / TOTAL
            met = rms <= RMS_TARGET and abs(total) <= TOTAL_TARGET
            print(f"{name}: steady rate off the target by {rms:.2f} % RMS (target <= {RMS_TARGET:g}), poured "
                  f"{trial.poured / 1e3:.2f} t = {total:+.2f} % of the total (target within {TOTAL_TARGET:g} %), "
                  f"max {trial.max_rate:.0f} kg/s, {trial.plan.time[-1]:.0f} s of crane time in {wall:.1f} s: "
                  + ("met" if met else "MISSED") + (f"; unmet: {list(trial.plan.unmet)}" if trial.plan.unmet else ""))
    settings = ControllerSettings()
    start = time.perf_counter()
    loop = try_closed_loop(plant, CHARGE, 0.32, 0.26, PourTarget(RATE, TOTAL, True), settings)
    wall = time.perf_counter() - start
    rms = loop.rms_rate_error_percent(RATE, 20.0)
    total = 100.0 * (loop.poured - TOTAL) / TOTAL
    peak = float(loop.rate.max())
    met = rms <= 5.0 and abs(total) <= 1.0 and peak <= settings.max_pour_rate
    print(f"closed loop, plant c 0.26, controller from 0.32: {rms:.2f} % RMS after 20 s of pouring (target <= 5), "
          f"poured {loop.poured / 1e3:.2f} t = {total:+.2f} % (target within 1 %), max {peak:.0f} kg/s (limit "
          f"{settings.max_pour_rate:.0f}), c estimate at the end {loop.c_estimate[-1]:.3f}, ended "
          f"{loop.final.state.value} ({loop.final.reason}), in {wall:.1f} s: " + ("met" if met else "MISSED"))


if __name__ == "__main__":
    main()
