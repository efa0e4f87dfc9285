"""What survives a restart: each node killed mid-pour (SIGKILL), the launcher restarts it.

The flow and the comparator resume from their checkpoints (the charge, the poured mass, the
running means); the friction node holds no state; the crane model cannot keep its PyBullet
state, so it says ERROR and a hoist-mode result is refused.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.bag import bag_topics, read_messages
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import CHECKPOINT_PERIOD
from ladle_twin_ros.offline.pipeline import replay_angle
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
SPEC = ChargeSpec("restart_charge", 11, 0.32, 331500.0, (0, 5, 20, 100), (0, 0, 24, 88))


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_charge(SPEC, load_plant(), tmp_path_factory.mktemp("restart"))


def _topic(recorded: Path, topic: str) -> list[Any]:
    names = {n for n in bag_topics(recorded) if n.endswith("/" + topic)}
    return [m.message for m in read_messages(recorded, names)]


def _replay_killing(bag: Path, out: Path, node: str, *extra: str, after: float = 0.0,
                    at_line: str = "of its own") -> subprocess.CompletedProcess[str]:
    """Replay, SIGKILL ``node`` ``after`` s of wall time past the output line ``at_line`` (a
    fast replay's progress, "replay: t = 20 s"), let the launcher restart it."""
    ns = f"/rs_{uuid.uuid4().hex[:8]}"
    proc = subprocess.Popen([*CLI, "replay", str(bag), "--record", str(out), "--namespace", ns,
                             "--bag-namespace", "/", "--progress", "lines", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if at_line in line:
            break
    else:
        stdout, stderr = proc.communicate(timeout=60)
        pytest.fail(f"the replay ended before {at_line!r} (rc {proc.returncode}):\n{stdout}\n{stderr}")
    time.sleep(after)
    found = subprocess.run(["pgrep", "-f", f"ladle_twin_ros.nodes.{node}.*__ns:={ns}"], capture_output=True,
                           text=True, check=False).stdout.split()
    assert found, f"{node} not running"
    for pid in found:
        os.kill(int(pid), 9)
    stdout, stderr = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


FLOW_RATE = 4  # --rate of the flow restart test
# --rate of the comparator's: killed at 30 s of a 100 s bag, its restart must come within the
# rest of the bag's wall time (at 8 that was 9 s, and a machine with two busy processes beside the
# suite once took longer: the replay ended on the dead comparator's means)
COMPARATOR_RATE = 4
# angle mode: the crane model's step touches neither the flow nor the comparison, and by the wall
# clock at 5 ms it costs a fifth of the CPU it takes at the default 1 ms
ANGLE_STEP = ("--time-step", "0.005")


def test_flow_node_resumes_the_pour(bag: Path, tmp_path: Path) -> None:
    """Killed at 30 s of bag (a third of the pour) of a --rate 4 replay: the same charge, at most the
    checkpoint period poured again, the curve within 1 % of the charge of the offline replay, the
    mean error as offline."""
    out = tmp_path / "rec"
    # the tilts missed while it is down (its restart's wall time, times the rate: a loaded machine
    # doubles it) are interpolated: at rate 8 that was up to 1.02 % of the charge
    proc = _replay_killing(bag, out, "flow_node", "--rate", str(FLOW_RATE), *ANGLE_STEP, at_line="replay: t = 30 s")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "restarted nodes: {'flow_node': 1}" in proc.stdout
    offline = replay_angle(read_charge(bag), load_plant(), 0.32)
    m0 = offline.initial_hm_mass
    pours = _topic(out, "twin/pour")
    t = np.array([stamp_seconds(p.header.stamp) for p in pours])
    poured = np.array([p.poured_mass for p in pours])
    assert all(p.initial_mass == pytest.approx(m0, rel=1e-9) for p in pours)  # not weighed again
    # It goes on from its last checkpoint (every CHECKPOINT_PERIOD of wall time): what it poured
    # after that and before its death is poured again, from there, once: at most
    # that period's bag time, and the flow of it. The bag holds both processes' states by stamp,
    # so over the stamps poured twice they interleave: each process's own curve never goes back.
    first, again = ([p for p in pours if p.resumed == r] for r in (False, True))
    assert first and again
    for states in (first, again):
        assert all(stamp_seconds(b.header.stamp) > stamp_seconds(a.header.stamp) and
                   b.poured_mass >= a.poured_mass - 1e-6 for a, b in itertools.pairwise(states))
    resumed = [float(kv.value) for a in _topic(out, "diagnostics") for s in a.status
               if s.name == "ladle_twin/flow_node" for kv in s.values if kv.key == "resumed_from_checkpoint_at"]
    assert resumed and SPEC.knots_s[1] < resumed[0] < SPEC.knots_s[-1] - 10, resumed  # mid-pour
    t_first, t_again = (stamp_seconds(p.header.stamp) for p in (first[-1], again[0]))
    # a checkpoint is saved with what was integrated, at most once per period: what is poured
    # again is up to the period's bag time and one tilt interval (every 2 s of bag)
    again_at_most = CHECKPOINT_PERIOD * FLOW_RATE + SPEC.angle_period_s + 0.2
    assert resumed[0] < t_again and t_first - t_again <= again_at_most, (resumed, t_first, t_again)
    # poured again: what the charge pours between those stamps (offline), not counted twice
    again_poured = first[-1].poured_mass - again[0].poured_mass
    between = float(np.diff(np.interp([t_again, t_first], offline.curve.time, offline.curve.poured_mass))[0])
    assert again_poured == pytest.approx(between, abs=0.005 * m0), (again_poured, between)
    worst = float(np.max(np.abs(poured - np.interp(t, offline.curve.time, offline.curve.poured_mass))))
    print(f"flow restarted: resumed at t = {resumed[0]:.1f} s; worst poured mass off offline {worst / 1e3:.2f} t "
          f"= {100 * worst / m0:.2f} % of the charge")
    assert worst <= 0.01 * m0
    assert poured[-1] > 0.99 * float(offline.curve.poured_mass[-1])  # to the end (still draining there)
    last = _topic(out, "twin/weight_comparison")[-1]
    assert last.mean_error_percent == pytest.approx(offline.error.error_percent, abs=0.3)


def test_comparator_keeps_its_running_means(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "rec"
    proc = _replay_killing(bag, out, "comparator_node", "--rate", str(COMPARATOR_RATE), *ANGLE_STEP,
                           at_line="replay: t = 30 s")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "restarted nodes: {'comparator_node': 1}" in proc.stdout
    offline = replay_angle(read_charge(bag), load_plant(), 0.32)
    comparisons = _topic(out, "twin/weight_comparison")
    counts = [c.sample_count for c in comparisons]
    # It goes on from its last checkpoint (saved every CHECKPOINT_PERIOD of wall time): what it
    # compared after that and before its death is compared no more, at most that period's load
    # cells (10 Hz at the replay's rate); it never starts over.
    drops = [a - b for a, b in itertools.pairwise(counts) if b < a]
    assert len(drops) <= 1 and sum(drops) <= CHECKPOINT_PERIOD * COMPARATOR_RATE * 10 + 2, (
        "the running mean started over", drops)
    last = comparisons[-1]
    print(f"comparator restarted: {last.sample_count} samples (offline {offline.error.samples}), mean "
          f"{last.mean_error_percent:.3f} % (offline {offline.error.error_percent:.3f} %)")
    # the running means go on: a comparison adds at most its one sample to the count, in the
    # process before the kill and in the one after it; the load cells of the seconds it was down
    # are lost (volatile input), however long that took on a loaded machine
    steps = [b - a for a, b in itertools.pairwise(counts) if b >= a]
    assert set(steps) <= {0, 1}, sorted(set(steps))
    assert last.sample_count < offline.error.samples
    assert last.mean_error_percent == pytest.approx(offline.error.error_percent, abs=0.1)


def test_a_crane_model_restart_invalidates_a_hoist_mode_result(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "rec"
    proc = _replay_killing(bag, out, "crane_model_node", "--fast", "--mode", "hoist", "--time-step", "0.005",
                           at_line="replay: t = 20 s")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "restarted mid-replay and lost its state" in proc.stderr, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    crane = [s for a in _topic(out, "diagnostics") for s in a.status if s.name == "ladle_twin/crane_model_node"]
    errors = [s for s in crane if s.level == 2 and "restarted" in s.message]
    assert errors, "the restarted crane model did not report ERROR"
    # for the rest of the run: the ladle it met on restarting is no new one (its state is lost)
    assert crane[-1].level == 2 and "restarted" in crane[-1].message, crane[-1]
