"""`ladle-twin` end to end on the shipped sample bags (real bags, real processes)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.corrupt import write_damaged

from ladle_twin_ros.io.bag import read_messages
from ladle_twin_ros.resources import bag_path

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, check=False)


def test_calibrate_json_recovers_true_c() -> None:
    bags = [bag_path(n) for n in ("charge_1", "charge_2")]
    proc = _run("calibrate", *map(str, bags), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    for bag in bags:
        truth = json.loads((bag.parent / f"{bag.name}.truth.json").read_text())["true_c"]
        r = result["bags"][str(bag)]
        assert set(r) >= {"best_c", "error_percent", "error_percent_first75"}
        assert r["best_c"] == truth
        assert abs(r["optimum_c"] - truth) < 0.02
        # small at the true c, large 0.2 away (the sweep is what Fig. 14 plots)
        at_truth = r["sweep"][f"{truth:.1f}"]
        assert at_truth < 0.5
        away = [r["sweep"][k] for k in (f"{truth - 0.2:.1f}", f"{truth + 0.2:.1f}") if k in r["sweep"]]
        assert away and all(e > 1.0 and e > 5 * at_truth for e in away), r["sweep"]
        assert set(r) >= {"optimum_error_percent", "optimum_error_percent_first75"}
        assert r["optimum_error_percent_first75"] >= 0.0
    # the mean of the continuous optima, not of the 0.1-grid values
    optima = [result["bags"][str(bag)]["optimum_c"] for bag in bags]
    assert result["mean_c"] == pytest.approx(sum(optima) / len(optima), rel=1e-12)


def test_replay_offline_records_outputs(tmp_path: Path) -> None:
    out = tmp_path / "twin_out"
    proc = _run("replay", str(bag_path("charge_1")), "--offline", "--record", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "error % over the pour" in proc.stdout
    msgs = list(read_messages(out))
    assert {m.topic for m in msgs} == {"/twin/pour", "/twin/weight_comparison"}  # resolved, as recorded
    pour = [m.message for m in msgs if m.topic == "/twin/pour"]
    comp = [m.message for m in msgs if m.topic == "/twin/weight_comparison"]
    assert len(pour) > 2000 and len(comp) > 2000
    assert all(abs(p.poured_mass + p.remaining_mass - p.initial_mass) < 1e-6 * p.initial_mass for p in pour)
    assert pour[-1].remaining_mass < 1.0
    assert comp[-1].pouring_started and not math.isnan(comp[-1].mean_error_percent)


def test_not_a_bag_exits_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("nope")
    proc = _run("replay", str(junk), "--offline")
    assert proc.returncode == 2
    assert "not a readable rosbag2 bag" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_samples_are_counted(tmp_path: Path) -> None:
    """NaN angles and load cells, a gap and out-of-order stamps: replayed to the end, counted."""
    dst = tmp_path / "bad"
    write_damaged(bag_path("charge_1"), dst, gap_s=(100.0, 110.0), nan_angle_every=40, inf_cell_every=97,
                  backwards_every=501, backwards_s=5)
    proc = _run("replay", str(dst), "--offline")
    assert proc.returncode == 0, proc.stderr
    assert "crane/ladle_angle:non_finite" in proc.stdout
    assert "crane/load_cells:non_finite" in proc.stdout
    assert "crane/load_cells:time_backwards" in proc.stdout
