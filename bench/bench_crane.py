"""Real-time factor of a pour in the full crane model vs a bare stepSimulation loop.

Both run the same bodies in this process, at the default 1 ms step (explicit Eq. 1) and at
5 ms (implicit stick phase); the full
model adds Eq. 1 friction on four joints, the HM weight couple and the drive
loops every step, plus per-second HM and friction-term updates (as the nodes
do). Target (issue 4): full model >= 0.7x the bare loop's speed.

    python bench/bench_crane.py [DURATION_S]     (default 600 s, as a whole pour)
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import pybullet as pb

from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand
from ladle_twin_ros.core.kinematics import commands_from_tilt
from ladle_twin_ros.core.plant import load_plant


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 600.0
    for step in (1e-3, 5e-3):
        run(duration, step)


def run(duration: float, time_step: float) -> None:
    plant = load_plant()
    t = np.arange(0.0, duration + 1.0, 1.0)
    tilt = np.radians(np.interp(t, [0, 0.1 * duration, duration], [0, 20, 88]))
    hm = np.interp(t, [0, 0.15 * duration, 0.95 * duration], [plant.hm_mass, plant.hm_mass, 0.0])
    cmd = commands_from_tilt(t, tilt, plant)
    with CraneModel(plant, time_step=time_step) as model:
        start = time.perf_counter()
        for k in range(t.size - 1):
            model.set_command(DriveCommand(cmd.main_hoist_rpm[k], cmd.aux_hoist_rpm[k],
                                           cmd.main_trolley_speed[k], cmd.aux_trolley_speed[k]))
            model.set_hm_mass(float(hm[k]))
            model.update_friction_from_loads()
            model.run_for(1.0)
        full = time.perf_counter() - start
        final = model.state()
        steps = round(duration / model.dt)
        start = time.perf_counter()
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=model._client)
        bare = time.perf_counter() - start
    print(f"pour of {duration:.0f} s at {time_step * 1e3:.0f} ms ({steps} steps); final tilt {math.degrees(final.tilt):.2f} deg "
          f"(target {math.degrees(tilt[-1]):.2f}), loop error {final.loop_error * 1e3:.4f} mm")
    print(f"full model: {full:.2f} s wall, real-time factor {duration / full:.1f}x")
    print(f"bare stepSimulation, same bodies: {bare:.2f} s wall, real-time factor {duration / bare:.1f}x")
    print(f"ratio full / bare speed: {bare / full:.2f} (target >= 0.7)\n")


if __name__ == "__main__":
    main()
