"""Wall time of one sample charge through the DDS graph (--fast), --offline, and the bare crane.

All three in this run, on the same 5-minute sample charge (hoist mode: the crane
model drives the flow, so the three do comparable work):
  - ``ladle-twin replay BAG --fast --mode hoist`` (four node processes + player, lockstep /clock)
  - the --offline pipeline in this process (crane model + friction + flow + comparison)
  - the crane model alone on the same commands
plus the offline angle-driven replay, and all three again at 5 ms steps (implicit stick).
Targets: --offline >= 20x real time (issue 5); the DDS replay (the whole command, start-up of
the five processes included) within 1.5x of --offline at both steps (issue 17; issue 5 asked 2x).

    python bench/bench_replay.py [BAG]
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.pipeline import replay_angle, replay_hoist
from ladle_twin_ros.params import DEFAULTS
from ladle_twin_ros.resources import bag_path

RATIO_TARGET = 1.5


def _dds_replay(bag: Path, *extra: str) -> tuple[float, float]:
    """Wall time of ``ladle-twin replay --fast --mode hoist``: whole command (start-up of the
    five processes included) and the replay itself (as the command reports it)."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "ladle_twin_ros.cli", "replay", str(bag), "--fast",
                           "--mode", "hoist", *extra], capture_output=True, text=True, check=False)
    total = time.perf_counter() - start
    found = re.search(r"of bag in ([0-9.]+) s through the DDS graph", proc.stdout)
    if proc.returncode != 0 or found is None:
        raise SystemExit(f"DDS replay {extra} failed: {proc.stdout}{proc.stderr}")
    return total, float(found.group(1))


def main() -> None:
    bag = Path(sys.argv[1]) if len(sys.argv) > 1 else bag_path("charge_1")
    plant = load_plant()
    record = read_charge(bag)
    duration = float(record.hoist_time[-1] - record.hoist_time[0])

    dds, dds_replay = _dds_replay(bag)

    start = time.perf_counter()
    offline = replay_hoist(record, plant, plant.flow_resistance_coefficient)
    t_offline = time.perf_counter() - start

    start = time.perf_counter()
    offline5 = replay_hoist(record, plant, plant.flow_resistance_coefficient,
                            DEFAULTS.with_values("crane_model_node", time_step=5e-3))
    t_offline5 = time.perf_counter() - start

    dds5, dds5_replay = _dds_replay(bag, "--time-step", "0.005")

    start = time.perf_counter()
    replay_angle(record, plant, plant.flow_resistance_coefficient)
    t_angle = time.perf_counter() - start

    def bare_crane(time_step: float) -> float:
        start = time.perf_counter()
        with CraneModel(plant, time_step=time_step) as model:
            for k in range(record.hoist_time.size):
                model.set_command(DriveCommand(*(float(v) for v in record.hoist[k])))
                if k + 1 < record.hoist_time.size:
                    model.run_for(float(record.hoist_time[k + 1] - record.hoist_time[k]))
        return time.perf_counter() - start

    t_bare, t_bare5 = bare_crane(1e-3), bare_crane(5e-3)

    print(f"charge {bag.name}: {duration:.0f} s; offline hoist-mode error {offline.error.error_percent:.2f} %")
    print(f"DDS graph --fast --mode hoist (incl. start-up): {dds:6.1f} s wall = {duration / dds:6.1f}x real time"
          f" (replay alone {dds_replay:.1f} s)")
    print(f"--offline --mode hoist:                         {t_offline:6.1f} s wall = "
          f"{duration / t_offline:6.1f}x real time")
    print(f"--offline --mode angle:                         {t_angle:6.2f} s wall = "
          f"{duration / t_angle:6.0f}x real time")
    print(f"bare crane model, same commands:                {t_bare:6.1f} s wall = "
          f"{duration / t_bare:6.1f}x real time")
    print(f"5 ms steps (implicit stick): DDS {dds5:6.1f} s = {duration / dds5:5.1f}x (replay alone "
          f"{dds5_replay:.1f} s), offline {t_offline5:6.1f} s = {duration / t_offline5:5.1f}x "
          f"(error {offline5.error.error_percent:.2f} %), bare crane {t_bare5:5.1f} s = "
          f"{duration / t_bare5:5.1f}x")
    print(f"ratios DDS / offline hoist (target <= 1.5): 1 ms {dds / t_offline:.2f} "
          f"(replay alone {dds_replay / t_offline:.2f}), 5 ms {dds5 / t_offline5:.2f} "
          f"(replay alone {dds5_replay / t_offline5:.2f}); offline hoist / bare crane = "
          f"{t_offline / t_bare:.2f} (1 ms), {t_offline5 / t_bare5:.2f} (5 ms)")
    for step, offline_x, ratio in (("1 ms", duration / t_offline, dds / t_offline),
                                   ("5 ms", duration / t_offline5, dds5 / t_offline5)):
        verdict = "both met" if offline_x >= 20 and ratio <= RATIO_TARGET else "not met"
        print(f"targets at {step}: offline {offline_x:.1f}x (>= 20), DDS/offline {ratio:.2f} "
              f"(<= {RATIO_TARGET:g}, start-up included): {verdict}")


if __name__ == "__main__":
    main()
