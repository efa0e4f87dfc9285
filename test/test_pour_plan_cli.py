"""`ladle-twin pour-plan` end to end: the plan's commands as a bag, tried on the twin in hoist
mode (PyBullet crane), the JSON report and the plot; what cannot be met is listed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ladle_twin_ros.io.bag import bag_topics, read_messages

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
KEYS = {"rms_rate_error_percent", "max_rate_kg_s", "poured_kg", "duration_s", "unmet", "total_error_percent",
        "flow_start_s", "steady_s", "planned_rms_rate_error_percent", "bag", "c", "plant_c", "charge_kg",
        "target_rate_kg_s", "target_total_kg"}


def _plan(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, "pour-plan", *args], capture_output=True, text=True, timeout=300, check=False)


def test_a_plan_tried_on_the_twin_meets_its_target(tmp_path: Path) -> None:
    out = tmp_path / "plan"
    proc = _plan("--target-rate", "2500", "--total", "150000", "--out", str(out), "--json", "--plot",
                 str(tmp_path / "plan.png"))
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert set(report) == KEYS
    assert report["unmet"] == [] and report["rms_rate_error_percent"] < 3.0
    assert abs(report["total_error_percent"]) < 0.5 and report["max_rate_kg_s"] < 2500 * 1.03
    assert (tmp_path / "plan.png").stat().st_size > 20_000
    # the bag: what a PLC would send, as ROS 2 recorders store it
    assert {"/crane/hoist_cmd", "/crane/load_cells", "/crane/ladle_angle"} <= set(bag_topics(out))
    commands = [m.message for m in read_messages(out, {"/crane/hoist_cmd"})]
    assert len(commands) == pytest.approx(report["duration_s"] / 0.1, abs=2)
    assert max(abs(c.aux_hoist_rpm) for c in commands) > 10.0


def test_a_target_beyond_the_crane_is_listed_as_unmet(tmp_path: Path) -> None:
    proc = _plan("--target-rate", "30000", "--ramp", "2", "--out", str(tmp_path / "fast"))
    assert proc.returncode == 0, proc.stderr
    # 30 t/s: beyond what the lip gives even at the tilt limit (the head is bounded by the depth held)
    assert "unmet: from" in proc.stdout and "a rate too high for the lip" in proc.stdout, proc.stdout


def test_bad_arguments_are_one_line(tmp_path: Path) -> None:
    (tmp_path / "exists").mkdir()
    bad_profile = tmp_path / "profile.csv"
    bad_profile.write_text("time_s,rate_kg_s\n0,100\nten,200\n")
    for args, message in (
            (("--target-rate", "2500", "--out", str(tmp_path / "exists")), "exists"),
            (("--target-rate", "0", "--out", str(tmp_path / "a")), "--target-rate must be > 0"),
            (("--target-rate", "2500", "--profile", str(bad_profile), "--out", str(tmp_path / "b")), "line 3"),
            (("--target-rate", "2500", "--total", "-5", "--out", str(tmp_path / "c")), "total to pour")):
        proc = _plan(*args)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, (args, proc.stderr)
