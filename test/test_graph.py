"""The live DDS graph: real node processes, a real player, a short synthetic charge.

Each replay runs the four nodes as OS processes through `ladle-twin replay
--fast` (lockstep with /clock) and asserts on the recorded bag.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from helpers.corrupt import write_damaged

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.graph.domains import claim_domain
from ladle_twin_ros.io.bag import bag_topics, read_messages
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.pipeline import estimate_charge, replay_angle, replay_hoist
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.params import load_twin_params
from ladle_twin_ros.resources import bag_path, config_path

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
TRUE_C = 0.35
SHORT = ChargeSpec("short_charge", 7, TRUE_C, 331500.0, (0, 5, 20, 90), (0, 0, 20, 88))
# angle mode: the crane model's step touches neither the flow nor the comparison, and at 5 ms the
# graph plays about twice as fast as at the default 1 ms
ANGLE_STEP = ("--time-step", "0.005")


# hoist mode, where every crane state is a DDS round trip: a shorter pour
BRIEF = ChargeSpec("brief_charge", 8, TRUE_C, 331500.0, (0, 5, 15, 45), (0, 0, 25, 88))


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_charge(SHORT, load_plant(), tmp_path_factory.mktemp("bags"))


@pytest.fixture(scope="module")
def brief_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_charge(BRIEF, load_plant(), tmp_path_factory.mktemp("bags"))


def _replay(bag: Path, out: Path, *extra: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """One replay in a namespace of its own; no node process may outlive it."""
    ns = f"/t_{uuid.uuid4().hex[:8]}"
    step = ANGLE_STEP if "--mode" not in extra else ()
    proc = subprocess.run([*CLI, "replay", str(bag), "--fast", "--record", str(out), "--namespace", ns,
                           "--bag-namespace", "/", *step, *extra], capture_output=True, text=True, timeout=timeout,
                          check=False)
    left = subprocess.run(["pgrep", "-f", f"__ns:={ns}"], capture_output=True, text=True, check=False)
    assert not left.stdout.strip(), f"node processes outlived the replay: {left.stdout}"
    assert "fell behind" not in proc.stdout, proc.stdout + proc.stderr  # no output lost on the way
    return proc


def _topic(bag: Path, topic: str) -> list[Any]:
    """A recorded topic by its name relative to the replay's namespace (recorded resolved)."""
    names = [name for name in bag_topics(bag) if name.endswith("/" + topic)]
    assert len(names) == 1, (topic, bag_topics(bag))
    return [m.message for m in read_messages(bag, set(names))]


@pytest.fixture(scope="module")
def at_true_c(short_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "true_c"
    proc = _replay(short_bag, out, "--c", str(TRUE_C))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def _final_error(recorded: Path) -> float:
    return float(_topic(recorded, "twin/weight_comparison")[-1].mean_error_percent)


def test_error_small_at_true_c_large_away(short_bag: Path, at_true_c: Path, tmp_path: Path) -> None:
    """One c away (the offline sweep's tests cover the curve's shape on both sides)."""
    small = _final_error(at_true_c)
    assert small < 0.5
    out = tmp_path / "c_away"
    proc = _replay(short_bag, out, "--c", f"{TRUE_C - 0.2:.2f}")
    assert proc.returncode == 0, proc.stderr
    assert _final_error(out) > max(1.0, 4 * small)


def test_graph_agrees_with_offline(short_bag: Path, at_true_c: Path) -> None:
    plant = load_plant()
    offline = replay_angle(read_charge(short_bag), plant, TRUE_C)
    seconds, dds = _pour_at_seconds(at_true_c)
    off = np.interp(seconds, offline.curve.time, offline.curve.hm_mass)
    assert np.max(np.abs(dds - off)) < 0.005 * offline.initial_hm_mass
    assert _topic(at_true_c, "twin/pour")[-1].initial_mass == pytest.approx(offline.initial_hm_mass)
    # every output of the graph is in the recording
    for topic in ("twin/joint_states", "twin/friction", "twin/weight_comparison", "diagnostics"):
        assert _topic(at_true_c, topic), topic
    # each node reports the writers its input and /clock readers matched (the player sends
    # nothing before all have matched it): the crane model's and the flow's, the player's one
    last = {s.name: {kv.key: kv.value for kv in s.values} for a in _topic(at_true_c, "diagnostics") for s in a.status}
    matched = {name: {k.rpartition("/")[2]: v for k, v in values.items() if k.startswith("matched.")}
               for name, values in last.items()}
    assert matched["ladle_twin/crane_model_node"] == {"clock": "1", "load_cells": "1", "hoist_cmd": "1"}
    assert matched["ladle_twin/flow_node"] == {"clock": "1", "load_cells": "1", "ladle_angle": "1"}


def _pour_at_seconds(recorded: Path) -> tuple[np.ndarray, np.ndarray]:
    pour = _topic(recorded, "twin/pour")
    t = np.array([p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in pour])
    seconds = np.arange(math.ceil(t[0]), math.floor(t[-1]) + 1)
    return seconds, np.interp(seconds, t, [p.remaining_mass for p in pour])


def _pours(recorded: Path) -> tuple[np.ndarray, np.ndarray]:
    pour = _topic(recorded, "twin/pour")
    return (np.array([p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in pour]),
            np.array([p.remaining_mass for p in pour]))


def _assert_same_pour(recorded: Path, time: np.ndarray, hm: np.ndarray, initial: float, what: str,
                      until: float) -> None:
    """The recorded pour is ``time``/``hm`` within 1e-6 of the charge (not bit for bit: another
    machine's libm may round otherwise), up to ``until`` (the last load cell sample: how far past
    it a replay's last outputs reach before the player stops is the machine's)."""
    t, remaining = _pours(recorded)
    t, remaining, hm = t[t <= until], remaining[t <= until], hm[time <= until]
    time = time[time <= until]
    assert t.size == time.size and np.max(np.abs(t - time)) < 1e-6, (what, t.size, time.size)
    apart = float(np.max(np.abs(remaining - hm))) / initial
    print(f"hoist mode: {what} at most {apart:.2e} of the charge apart")
    assert apart < 1e-6, what


def test_hoist_mode_replays_repeat_and_equal_the_offline_run(brief_bag: Path, tmp_path: Path) -> None:
    """The PyBullet crane drives the flow and takes back its HM and the friction terms, each
    answering one of its states: three DDS replays (beside the rest of the suite) give the same
    pour, mean error and poured mass, and those of the in-process run."""
    step = ("--time-step", "0.005")
    outs = [tmp_path / f"hoist_{k}" for k in range(3)]
    results = []
    for out in outs:
        proc = _replay(brief_bag, out, "--mode", "hoist", "--c", str(TRUE_C), *step, "--json")
        assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
        assert "late_command" not in proc.stderr and "answer_late" not in proc.stderr  # all in the lockstep
        results.append((proc.stdout, proc.stderr))
    params = load_twin_params(config_path("twin.yaml")).with_values("crane_model_node", time_step=0.005)
    offline = replay_hoist(read_charge(brief_bag), load_plant(), TRUE_C, params)
    m0, cells_end = offline.initial_hm_mass, float(read_charge(brief_bag).cells_time[-1])
    first_t, first_hm = _pours(outs[0])
    for k, out in enumerate(outs[1:], 2):
        _assert_same_pour(out, first_t, first_hm, m0, f"DDS replay {k} vs 1", cells_end)
    _assert_same_pour(outs[0], offline.curve.time, offline.curve.hm_mass, m0, "DDS vs offline", cells_end)
    rows = [json.loads(stdout)["charges"][0] for stdout, _ in results]
    for row in rows:
        assert row["error_percent"] == pytest.approx(offline.error.error_percent, abs=1e-6)
        # the bag ends with the ladle at 88 deg, the last tonnes draining: poured by the last cells
        poured = m0 - float(np.interp(cells_end, offline.curve.time, offline.curve.hm_mass))
        assert row["poured_hm_kg"] == pytest.approx(poured, abs=1e-6 * m0)
    # from the bag's start: the flow got the crane's first joint states however late it matched
    assert first_t[0] == pytest.approx(0.0, abs=0.11)


def test_non_default_rates_reach_nodes_player_and_offline_alike(brief_bag: Path, tmp_path: Path) -> None:
    """A --params file with other rates, steps and weighing window: the nodes, the lockstep player
    and the offline pipeline all take them from the same parameter set, so the graph still
    matches the offline run (hoist mode, where every rate matters), and the recorded outputs come
    at the file's rates."""
    tree = yaml.safe_load(config_path("twin.yaml").read_text())
    changes = {"crane_model_node": {"publish_period": 0.05, "command_latency": 0.3, "time_step": 0.005},
               "friction_node": {"publish_period": 0.4},
               "flow_node": {"integration_step": 0.005, "publish_every": 40, "weigh_window": 3.0}}
    for node, values in changes.items():
        tree[node]["ros__parameters"].update(values)
    custom = tmp_path / "custom.yaml"
    custom.write_text(yaml.safe_dump(tree))
    params = load_twin_params(custom).with_values("flow_node", mode="hoist", flow_resistance_coefficient=TRUE_C)
    out = tmp_path / "custom_rates"
    proc = _replay(brief_bag, out, "--mode", "hoist", "--c", str(TRUE_C), "--params", str(custom))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    offline = replay_hoist(read_charge(brief_bag), load_plant(), TRUE_C, params)
    _assert_same_pour(out, offline.curve.time, offline.curve.hm_mass, offline.initial_hm_mass, "DDS vs offline",
                      float(read_charge(brief_bag).cells_time[-1]))
    # the same pour; the comparator's running mean and the offline comparison round otherwise
    assert _final_error(out) == pytest.approx(offline.error.error_percent, abs=1e-4)

    def period(topic: str) -> float:
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in _topic(out, topic)]
        return float(np.median(np.diff(stamps)))
    assert period("twin/joint_states") == pytest.approx(0.05, abs=1e-3)
    # the flow answers each crane state (every 40th grid step falls between them)
    assert period("twin/pour") == pytest.approx(0.05, abs=1e-3)


def test_killed_node_is_restarted(short_bag: Path, tmp_path: Path) -> None:
    ns = f"/kill_{uuid.uuid4().hex[:8]}"
    out = tmp_path / "killed"
    proc = subprocess.Popen([*CLI, "replay", str(short_bag), "--fast", "--record", str(out),
                             "--namespace", ns, "--bag-namespace", "/", "--progress", "lines", *ANGLE_STEP],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pattern = f"ladle_twin_ros.nodes.friction_node.*__ns:={ns}"
    killed = False
    assert proc.stdout is not None
    for line in proc.stdout:  # the replay reports its progress every 10 s of bag time
        if line.startswith("replay: t = 40 s"):
            deadline = time.monotonic() + 30.0
            while not killed and time.monotonic() < deadline:
                found = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True, check=False)
                for pid in found.stdout.split():
                    os.kill(int(pid), 9)
                    killed = True
                time.sleep(0.1)
            break
    stdout, stderr = proc.communicate(timeout=300)
    assert killed, "the friction node was not found at t = 40 s"
    assert proc.returncode == 0, stdout + stderr
    assert "restarted nodes: {'friction_node': 1}" in stdout
    friction = _topic(out, "twin/friction")
    assert friction and friction[-1].header.stamp.sec >= int(SHORT.knots_s[-1]) - 2


def test_bad_samples_replay_to_the_end(short_bag: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    write_damaged(short_bag, bad, gap_s=(30.0, 35.0), nan_angle_every=30, inf_cell_every=97,
                  backwards_every=301, backwards_s=3)
    out = tmp_path / "bad_out"
    proc = _replay(bad, out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    counts: dict[str, dict[str, int]] = {}
    for array in _topic(out, "diagnostics"):
        for status in array.status:
            values = {kv.key: int(kv.value) for kv in status.values if kv.key.startswith("rejected.")}
            counts.setdefault(status.name, {}).update(values)
    assert counts["ladle_twin/flow_node"].get("rejected.non_finite", 0) >= 1
    assert counts["ladle_twin/comparator_node"].get("rejected.non_finite_load_cells", 0) >= 1
    assert counts["ladle_twin/comparator_node"].get("rejected.time_backwards", 0) >= 1
    pour = _topic(out, "twin/pour")
    assert pour[-1].header.stamp.sec >= int(SHORT.knots_s[-1]) - 2  # replayed to the end


def test_not_a_bag_exits_2_before_starting_nodes(tmp_path: Path) -> None:
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("not: a bag\n")
    proc = subprocess.run([*CLI, "replay", str(junk), "--fast"], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2
    assert "error:" in proc.stderr and "Traceback" not in proc.stderr


def test_truth_file_matches(short_bag: Path) -> None:
    truth = json.loads((short_bag.parent / f"{SHORT.name}.truth.json").read_text())
    assert truth["true_c"] == TRUE_C


OTHER = ChargeSpec("other_charge", 8, 0.25, 326000.0, (0, 5, 25, 80), (0, 0, 22, 88))
RESULT_LINE = "error % over the pour: "


def _two_replays(bags: list[Path], *extra: str) -> list[subprocess.CompletedProcess[str]]:
    """Two replays started together, in the same namespace (the root, as a user would)."""
    procs = [subprocess.Popen([*CLI, "replay", str(bag), "--fast", *ANGLE_STEP, *extra], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for bag in bags]
    done = []
    for proc, bag in zip(procs, bags, strict=True):
        out, err = proc.communicate(timeout=300)
        done.append(subprocess.CompletedProcess([str(bag)], proc.returncode, out, err))
    return done


def _reported_error(proc: subprocess.CompletedProcess[str]) -> float:
    line = next(x for x in proc.stdout.splitlines() if RESULT_LINE in x)
    return float(line.split(RESULT_LINE)[1].split()[0])


def test_two_replays_at_once_do_not_mix(short_bag: Path, tmp_path: Path) -> None:
    """Each replay runs in a ROS domain of its own: both give their own offline result."""
    other = write_charge(OTHER, load_plant(), tmp_path)
    runs = _two_replays([short_bag, other])
    for proc, bag in zip(runs, (short_bag, other), strict=True):
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "of its own" in proc.stdout
        offline = replay_angle(read_charge(bag), load_plant(), 0.32)
        assert _reported_error(proc) == pytest.approx(offline.error.error_percent, abs=0.05), proc.stdout


def test_replays_sharing_a_domain_refuse_to_mix(short_bag: Path, tmp_path: Path) -> None:
    """Forced into one domain, a replay that sees another graph on its topics refuses (exit 1,
    one line); none reports a mixed result as success."""
    other = write_charge(OTHER, load_plant(), tmp_path)
    domain = str(claim_domain(int(os.environ["ROS_DOMAIN_ID"])))  # no other test's, held till exit
    runs = _two_replays([short_bag, other], "--domain-id", domain)
    refused = [p for p in runs if p.returncode == 1]
    assert refused, [(p.returncode, p.stdout[-300:]) for p in runs]
    for proc in refused:
        # the guard's line; or, when discovery let the other graph in unseen, the lockstep's: the
        # mixed graph stalls and the result is refused as not valid (seen once on a loaded run)
        assert "another graph shares this replay's topics" in proc.stderr or \
            "this result is not valid" in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
    for proc, bag in zip(runs, (short_bag, other), strict=True):
        if proc.returncode == 0:
            offline = replay_angle(read_charge(bag), load_plant(), 0.32)
            assert _reported_error(proc) == pytest.approx(offline.error.error_percent, abs=0.05)


def test_a_killed_recorder_leaves_a_readable_bag(tmp_path: Path) -> None:
    """SIGKILL (a crash, a power cut of the recorder): the bag reads back up to its last
    complete chunk, and its nodes stop."""
    ns = f"/rec_{uuid.uuid4().hex[:8]}"
    out = tmp_path / "killed_rec"
    proc = subprocess.Popen([*CLI, "replay", str(bag_path("charge_1")), "--fast", "--record", str(out),
                             "--namespace", ns, "--bag-namespace", "/", "--progress", "lines", *ANGLE_STEP],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("replay: t = 150 s"):
            proc.kill()
            break
    proc.wait(timeout=30)
    assert proc.returncode == -9
    assert not (out / "metadata.yaml").exists()  # the writer never closed
    pours = _topic(out, "twin/pour")
    assert pours and pours[-1].header.stamp.sec >= 100, len(pours)
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in pours]
    assert stamps == sorted(stamps)
    deadline = time.monotonic() + 20.0
    while subprocess.run(["pgrep", "-f", f"__ns:={ns}"], capture_output=True, check=False).stdout:
        assert time.monotonic() < deadline, "the nodes outlived their killed launcher"
        time.sleep(0.2)


def test_a_hoist_mode_replay_by_the_wall_clock_is_right_or_says_it_is_not(brief_bag: Path) -> None:
    """By the wall clock the crane model still steps on from each state only with its answers:
    at --rate 30 it trails the clock and is as right as --offline, or (a loaded machine: an answer
    a second late, the clock skipped) says it is not; a bag played far faster than it can step
    (300 s at --rate 1000, 1 ms steps) leaves its states short of the bag's end, and the replay
    says so, in --json too, and exits 1."""
    offline = replay_hoist(read_charge(brief_bag), load_plant(), 0.32,
                           load_twin_params(config_path("twin.yaml")).with_values("crane_model_node", time_step=0.005))
    ns = f"/late_{uuid.uuid4().hex[:8]}"
    proc = subprocess.run([*CLI, "replay", str(brief_bag), "--rate", "30", "--mode", "hoist", "--time-step",
                           "0.005", "--namespace", ns, "--bag-namespace", "/", "--json"], capture_output=True,
                          text=True, timeout=300, check=False)
    result = json.loads(proc.stdout)
    if proc.returncode == 0:  # the same pour (the comparator by the clock rounds its mean otherwise)
        assert result["valid"] and result["charges"][0]["error_percent"] == pytest.approx(
            offline.error.error_percent, abs=1e-3)
    else:
        assert not result["valid"] and "did not keep up with the clock" in result["invalid_because"][0], proc.stdout
    proc = subprocess.run([*CLI, "replay", str(bag_path("charge_1")), "--rate", "1000", "--mode", "hoist",
                           "--namespace", ns, "--bag-namespace", "/", "--json"], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "did not keep up with the clock" in proc.stderr and "this result is not valid" in proc.stderr
    assert "Traceback" not in proc.stderr
    result = json.loads(proc.stdout)  # the numbers come with what they are worth
    assert result["valid"] is False and "did not keep up with the clock" in result["invalid_because"][0]
    assert result["charges"]


HIGH_C = ChargeSpec("high_c_charge", 12, 0.42, 326000.0, (0, 5, 20, 90), (0, 0, 20, 88))


def test_the_estimator_node_equals_offline_and_a_flow_following_it_halves_the_error(tmp_path: Path) -> None:
    """replay --adapt-c of a charge poured at c = 0.42 (the plant's 0.32): estimator_node's
    twin/flow_estimate, every message, equals the offline estimator's estimate and predictions of
    the same stamp (the same samples, whatever their interleaving on the way), replay --json
    carries c at 25/50/75 % poured as offline; the live twin following the estimate has at most
    half the fixed-c mean error, near the offline twin that follows the offline estimate (the
    live flow takes each estimate as it arrives)."""
    bag = write_charge(HIGH_C, load_plant(), tmp_path)
    out = tmp_path / "adapt"
    proc = _replay(bag, out, "--adapt-c", "--json")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    row = json.loads(proc.stdout)["charges"][0]
    record = read_charge(bag)
    offline = estimate_charge(record, load_plant(), predict_every=5)
    expected = {round(e.time, 6): e for e in offline.estimates if e.prediction is not None}
    got = _topic(out, "twin/flow_estimate")
    assert len(got) == len(expected), (len(got), len(expected))
    for msg in got:
        e = expected[round(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, 6)]
        assert e.prediction is not None
        assert msg.flow_resistance_coefficient == pytest.approx(e.c, rel=1e-9)
        assert msg.flow_resistance_coefficient_sigma == pytest.approx(e.c_sigma, rel=1e-9)
        assert msg.remaining_mass == pytest.approx(e.hm_mass, rel=1e-9)
        assert msg.remaining_mass_in_30s == pytest.approx(e.prediction.hm_in_30s, rel=1e-9)
        assert msg.final_poured_mass_if_stopped == pytest.approx(e.prediction.final_poured_if_stopped, rel=1e-9)
    assert row["c_estimate_at"] == {f"{f:g}": pytest.approx(c, rel=1e-9) for f, c in offline.c_estimate_at.items()}
    assert abs(row["c_estimate_final"] - HIGH_C.c) <= 0.03
    fixed = replay_angle(record, load_plant(), 0.32).error.error_percent
    assert row["error_percent"] <= 0.5 * fixed, (row["error_percent"], fixed)
    assert row["error_percent_adaptive"] == row["error_percent"]
    # the graph's flow takes each estimate when it arrives, not in the lockstep: near the empty
    # angle the last tonnes drain at a rate that depends on c, so the two differ more there
    assert row["error_percent"] == pytest.approx(offline.adaptive.error.error_percent, abs=0.5)
    pours = _topic(out, "twin/pour")
    assert abs(pours[-1].flow_resistance_coefficient - HIGH_C.c) <= 0.03  # the flow poured on at the estimate
