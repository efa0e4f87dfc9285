"""pour_controller_node in a live graph: the twin (hoist mode: the PyBullet crane drives the
flow) is the crane it pours with, a helper stands for the rest of the plant (load cells from the
twin's HM, the target). It tilts to the lip, holds the target rate, and on disable tilts back to
upright at the limit rate and says why."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import yaml

from ladle_twin_ros.resources import config_path

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
PLANT = Path(__file__).parent / "helpers" / "pour_bench_plant.py"
RATE = 5000.0
POUR_S = 9.0  # s of pouring before the helper disables the target
TILT_RATE_DEG_S = 6.0


def test_the_controller_holds_the_rate_and_tilts_back_on_disable(tmp_path: Path) -> None:
    ns = f"/pc_{uuid.uuid4().hex[:8]}"
    tree = yaml.safe_load(config_path("twin.yaml").read_text())
    tree["pour_controller_node"]["ros__parameters"].update(ramp_s=2.0, max_pour_rate=6000.0)
    tree["crane_model_node"]["ros__parameters"].update(time_step=0.005)
    params = tmp_path / "twin.yaml"
    params.write_text(yaml.safe_dump(tree))
    # a crane allowed to tilt at 6 deg/s: the same test in half the time
    plant_tree = yaml.safe_load(config_path("reference_plant.yaml").read_text())
    plant_tree["crane"]["limits"]["max_tilt_rate_deg_s"] = TILT_RATE_DEG_S
    plant_file = tmp_path / "plant.yaml"
    plant_file.write_text(yaml.safe_dump(plant_tree))
    graph = subprocess.Popen([*CLI, "--plant", str(plant_file), "run", "--mode", "hoist", "--pour-control",
                              "--namespace", ns, "--params", str(params), "--log-dir", str(tmp_path / "logs")],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        helper = subprocess.run([sys.executable, str(PLANT), ns, str(RATE), str(POUR_S), "120"],
                                capture_output=True, text=True, timeout=180, check=False)
    finally:
        graph.send_signal(signal.SIGTERM)
        graph.wait(timeout=30)
    lines = [json.loads(x) for x in helper.stdout.splitlines() if x.startswith("{")]
    assert lines and "final" in lines[-1], helper.stdout[-2000:] + helper.stderr[-2000:]
    logs = "".join(p.read_text() for p in (tmp_path / "logs").glob("*.log"))
    assert lines[-1]["final"] == "aborted: disabled", (lines[-1], logs[-3000:])
    pours = lines[:-1]
    states = [p["controller"].split(":")[0] for p in pours]
    assert "approach" in states and "pouring" in states and "stopping" in states, sorted(set(states))
    t = np.array([p["t"] for p in pours])
    rate = np.array([p["rate"] for p in pours])
    tilt = np.array([p["tilt"] for p in pours])
    start = t[states.index("pouring")]
    steady = (t > start + 4.0) & (t < start + POUR_S) & (np.array(states) == "pouring")
    mean = float(np.mean(rate[steady]))
    print(f"pouring at {mean:.0f} kg/s (target {RATE:.0f}) over {np.count_nonzero(steady)} pour states; "
          f"tilt at most {math.degrees(tilt.max()):.1f} deg, back to {math.degrees(tilt[-1]):.2f} deg")
    assert abs(mean - RATE) < 0.05 * RATE
    assert rate.max() < 6000.0 * 1.05
    # back upright, at no more than the limit rate (the twin's tilt between pour states)
    assert tilt[-1] < math.radians(1.0)
    stamps = np.array([p["stamp"] for p in pours])
    back = t > t[states.index("stopping")]
    speeds = -np.diff(tilt[back]) / np.diff(stamps[back])
    assert np.max(speeds) < math.radians(TILT_RATE_DEG_S) * 1.3
