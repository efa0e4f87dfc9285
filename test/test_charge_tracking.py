"""The charge lifecycle (core.charges) on the sample bags and on two of them spliced back to
back, as plc-sim --loop or a shift bag present them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers.foreign_bag import write_foreign_copy, write_foreign_shift

from ladle_twin_ros.core.charges import ChargeTracker
from ladle_twin_ros.core.ladle_geometry import charge_capacity
from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.history.store import History
from ladle_twin_ros.io.bag import bag_topics, read_messages
from ladle_twin_ros.io.charge import ChargeRecord, read_charge
from ladle_twin_ros.offline.pipeline import (
    initial_hm_from_cells,
    replay_angle,
    replay_hoist,
    replay_hoist_charges,
    split_charges,
)
from ladle_twin_ros.offline.synthetic import SHIFT_1, ChargeSpec, ShiftSpec, write_charge, write_shift
from ladle_twin_ros.params import DEFAULTS
from ladle_twin_ros.resources import bag_path

PLANT = load_plant()
CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]


def _recorded(bag: Path, topic: str) -> list[Any]:
    return [m.message for m in read_messages(bag, {t for t in bag_topics(bag) if t.endswith(topic)})]


def _events(record: ChargeRecord, offset: float = 0.0) -> list[tuple[float, str, float]]:
    return ([(float(t) + offset, "tilt", float(a)) for t, a in zip(record.angle_time, record.angle, strict=True)]
            + [(float(t) + offset, "cells", float(m))
               for t, m in zip(record.cells_time, record.measured_hm(PLANT), strict=True)])


def _track(events: list[tuple[float, str, float]]) -> ChargeTracker:
    tracker = ChargeTracker(PLANT.ladle.empty_mass, charge_capacity(PLANT))
    for t, kind, value in sorted(events, key=lambda e: e[0]):
        if kind == "tilt":
            tracker.add_tilt(t, value)
        else:
            tracker.add_cells(t, value)
    tracker.finish(max(e[0] for e in events))
    return tracker


@pytest.mark.parametrize("name", ["charge_1", "charge_2", "charge_3"])
def test_each_sample_bag_is_one_complete_charge_weighed_as_the_flow_weighs(name: str) -> None:
    record = read_charge(bag_path(name))
    (charge,) = _track(_events(record)).charges
    assert charge.initial_hm_mass == initial_hm_from_cells(record, PLANT)
    assert charge.hooked_at == record.cells_time[0] and not charge.incomplete
    assert charge.pour_started_at is not None and 30.0 < charge.pour_started_at < 120.0


def test_two_charges_spliced_back_to_back() -> None:
    first, second = read_charge(bag_path("charge_1")), read_charge(bag_path("charge_2"))
    offset = float(first.cells_time[-1]) + 1.0
    charges = _track(_events(first) + _events(second, offset)).charges
    assert [(c.charge_id, c.end_reason) for c in charges] == [(1, "a new ladle came"), (2, "the stream ended")]
    assert charges[1].hooked_at == pytest.approx(offset + float(second.cells_time[0]))
    assert charges[1].initial_hm_mass == initial_hm_from_cells(second, PLANT)
    assert not any(c.incomplete for c in charges)
    # cut in the middle of the second pour: that one is incomplete
    cut = [e for e in _events(first) + _events(second, offset) if e[0] < offset + 120.0]
    assert [c.incomplete for c in _track(cut).charges] == [False, True]
    assert charges[0].ended_at is not None and np.isfinite(charges[0].ended_at)


def _spliced(first: ChargeRecord, second: ChargeRecord, offset: float) -> ChargeRecord:
    def cat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.concatenate([a, b])
    return ChargeRecord(cat(first.angle_time, second.angle_time + offset), cat(first.angle, second.angle),
                        cat(first.cells_time, second.cells_time + offset), cat(first.main_hoist_kg, second.main_hoist_kg),
                        cat(first.aux_hoist_kg, second.aux_hoist_kg), cat(first.hoist_time, second.hoist_time + offset),
                        np.concatenate([first.hoist, second.hoist]))


def test_each_charge_of_a_spliced_record_replays_as_its_own_bag() -> None:
    first, second = read_charge(bag_path("charge_1")), read_charge(bag_path("charge_2"))
    shift = _spliced(first, second, float(first.cells_time[-1]) + 1.0)
    parts = split_charges(shift, PLANT)
    assert [c.charge_id for c, _ in parts] == [1, 2]
    for (_, part), own in zip(parts, (first, second), strict=True):
        assert part.cells_time.size == own.cells_time.size and part.angle_time.size == own.angle_time.size
        mine, theirs = replay_angle(part, PLANT, 0.32), replay_angle(own, PLANT, 0.32)
        assert mine.initial_hm_mass == theirs.initial_hm_mass
        assert mine.error.error_percent == pytest.approx(theirs.error.error_percent, abs=0.05)
        assert mine.error.error_percent_first75 == pytest.approx(theirs.error.error_percent_first75, abs=0.05)


def test_replay_offline_of_a_shift_bag_gives_each_charge_as_its_own_bag(tmp_path: Path) -> None:
    """charge_1..3 back to back in one bag written by the independent MCAP writer: `replay
    --offline --json` finds three charges, each as its own bag's replay within 0.05 %; `calibrate
    --json` recovers each one's c."""
    names = ("charge_1", "charge_2", "charge_3")
    shift, offsets = write_foreign_shift([bag_path(n) for n in names], tmp_path / "shift.mcap")
    out = subprocess.run([*CLI, "replay", str(shift), "--offline", "--json"], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    charges = json.loads(out.stdout)["charges"]
    assert [c["charge_id"] for c in charges] == [1, 2, 3]
    for name, offset, charge in zip(names, offsets, charges, strict=True):
        own = replay_angle(read_charge(bag_path(name)), PLANT, 0.32)
        assert charge["start_s"] == pytest.approx(offset, abs=0.01)
        assert charge["initial_hm_kg"] == pytest.approx(own.initial_hm_mass, rel=1e-12)
        assert charge["error_percent"] == pytest.approx(own.error.error_percent, abs=0.05)
        assert charge["error_percent_first75"] == pytest.approx(own.error.error_percent_first75, abs=0.05)
        assert not charge["incomplete"] and 0.2 < charge["optimum_c"] < 0.5
    text = subprocess.run([*CLI, "replay", str(shift), "--offline"], capture_output=True, text=True,
                          timeout=120, check=False).stdout
    assert "3 charges" in text and text.count("  charge ") == 3 and "shift: mean error %" in text
    cal = subprocess.run([*CLI, "calibrate", str(shift), "--json"], capture_output=True, text=True, timeout=300,
                         check=False)
    assert cal.returncode == 0, cal.stderr
    per_charge = json.loads(cal.stdout)["bags"][str(shift)]["charges"]
    truths = [json.loads((bag_path(n).parent / f"{n}.truth.json").read_text())["true_c"] for n in names]
    assert [c["charge_id"] for c in per_charge] == [1, 2, 3]
    for row, charge, truth in zip(per_charge, charges, truths, strict=True):
        assert row["optimum_c"] == pytest.approx(charge["optimum_c"], abs=1e-3)  # the same fit as replay --json
        assert row["optimum_c"] == pytest.approx(truth, abs=0.06)  # recovers each charge's c
        assert row["start_s"] == charge["start_s"] and row["initial_hm_kg"] == charge["initial_hm_kg"]


def test_shift_1_each_charge_as_its_own_bag(tmp_path: Path) -> None:
    """The shipped shift (set-downs, hooks only, lifts, one splice): `replay --offline --json`
    finds its four charges, each within 0.05 % of the bag the generator makes for that charge
    alone; `calibrate --json` recovers each charge's c (its report: test_cli's demo test)."""
    shift = bag_path("shift_1")
    truth = json.loads((shift.parent / "shift_1.truth.json").read_text())["charges"]
    out = subprocess.run([*CLI, "replay", str(shift), "--offline", "--json"], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    charges = json.loads(out.stdout)["charges"]
    assert [c["end_reason"] for c in charges] == ["set down", "set down", "a new ladle came", "set down"]
    for spec, charge, true in zip(SHIFT_1.charges, charges, truth, strict=True):
        # as `replay --offline` takes that bag: its charge from its ladle hooked
        ((_, alone),) = split_charges(read_charge(write_charge(spec, PLANT, tmp_path)), PLANT)
        own = replay_angle(alone, PLANT, 0.32)
        assert charge["initial_hm_kg"] == pytest.approx(own.initial_hm_mass, rel=1e-9)
        assert charge["error_percent"] == pytest.approx(own.error.error_percent, abs=0.05)
        assert charge["error_percent_first75"] == pytest.approx(own.error.error_percent_first75, abs=0.05)
        # hooked during the lift (at once after the splice: no lift)
        assert true["lift_start_s"] <= charge["start_s"] <= true["offset_s"] - spec.lift_s / 2
        assert charge["end_s"] <= true["set_down_end_s"] + 0.1 and not charge["incomplete"]
    cal = subprocess.run([*CLI, "calibrate", str(shift), "--json"], capture_output=True, text=True, timeout=300,
                         check=False)
    assert cal.returncode == 0, cal.stderr
    rows = json.loads(cal.stdout)["bags"][str(shift)]["charges"]
    assert [r["optimum_c"] for r in rows] == pytest.approx([t["true_c"] for t in truth], abs=0.02)
    # offline --record: every charge's outputs, and a summary of each that ended before the bag
    rec = tmp_path / "rec"
    subprocess.run([*CLI, "replay", str(shift), "--offline", "--record", str(rec)], capture_output=True, timeout=120,
                   check=True)
    from ladle_twin_ros.io.bag import read_messages

    summaries = [m.message for m in read_messages(rec, {"/twin/charges"})]
    assert [s.charge_id for s in summaries] == [1, 2, 3, 4]
    for summary, charge in zip(summaries, charges, strict=True):
        assert summary.mean_error_percent == pytest.approx(charge["error_percent"], abs=1e-9)
        assert summary.optimum_flow_resistance_coefficient == pytest.approx(charge["optimum_c"], abs=1e-9)
        assert summary.end_reason == charge["end_reason"] and summary.initial_mass == charge["initial_hm_kg"]
    pours = {m.message.charge_id for m in read_messages(rec, {"/twin/pour"})}
    assert pours == {1, 2, 3, 4}


def test_the_dds_graph_follows_a_shift_charge_by_charge(tmp_path: Path) -> None:
    """The shipped shift, as the independent MCAP writer writes it, through the live graph
    (--fast, angle mode): the flow weighs each new ladle, the comparator restarts its means and
    summarizes each finished charge on twin/charges, every output carries its charge_id, and
    `replay --json` equals `replay --offline --json` charge by charge."""
    shift = write_foreign_copy(bag_path("shift_1"), tmp_path / "shift.mcap")
    offline = json.loads(subprocess.run([*CLI, "replay", str(shift), "--offline", "--json"], capture_output=True,
                                        text=True, timeout=120, check=True).stdout)["charges"]
    out = tmp_path / "rec"
    # angle mode: the crane model's step (5 ms, as docs/performance.md recommends for shifts) does not
    # touch the flow or the comparison
    live = subprocess.run([*CLI, "replay", str(shift), "--fast", "--time-step", "0.005", "--record", str(out),
                           "--json"],
                          capture_output=True, text=True, timeout=600, check=False)
    assert live.returncode == 0, live.stdout + live.stderr
    rows = json.loads(live.stdout)["charges"]  # stdout holds the JSON only

    def topic(name: str) -> list[Any]:
        return _recorded(out, name)
    comparisons = topic("twin/weight_comparison")
    pours = topic("twin/pour")
    assert sorted({p.charge_id for p in pours}) == [1, 2, 3, 4]
    for charge, row in zip(offline, rows, strict=True):
        own = [c for c in comparisons if c.charge_id == charge["charge_id"]]
        assert own[-1].mean_error_percent == pytest.approx(charge["error_percent"], abs=0.05), charge
        initial = {p.initial_mass for p in pours if p.charge_id == charge["charge_id"]}
        assert len(initial) == 1 and initial.pop() == pytest.approx(charge["initial_hm_kg"], rel=1e-9)
        counts = [c.sample_count for c in own]
        assert counts == sorted(counts)  # each charge's running mean from its own start
        # replay --json (live) = replay --offline --json, charge by charge
        assert row["charge_id"] == charge["charge_id"] and row["c"] == charge["c"]
        for key in ("error_percent", "error_percent_first75"):
            assert row[key] == pytest.approx(charge[key], abs=0.05), (key, row)
        assert row["optimum_c"] == pytest.approx(charge["optimum_c"], abs=0.01)
        assert (row["start_s"], row["end_s"]) == pytest.approx((charge["start_s"], charge["end_s"]), abs=0.01)
        assert [row[k] for k in ("end_reason", "incomplete", "inputs_missing")] == \
            [charge[k] for k in ("end_reason", "incomplete", "inputs_missing")]
        assert row["initial_hm_kg"] == pytest.approx(charge["initial_hm_kg"], rel=1e-9)
        assert row["poured_hm_kg"] == pytest.approx(charge["poured_hm_kg"], rel=1e-3)
        assert not row["node_restarted"]
        assert (row["ladle_id"], row["heat_id"]) == (charge["ladle_id"], charge["heat_id"])
    # the ladle tracking's, through crane/ladle_id: the last before a spliced ladle is not the next one's
    assert [(r["ladle_id"], r["heat_id"]) for r in rows] == [(s.ladle_id, s.heat_id) for s in SHIFT_1.charges]
    # each ended before the bag did: summarized by the graph on twin/charges
    summaries = topic("twin/charges")
    assert [s.charge_id for s in summaries] == [1, 2, 3, 4]
    assert [r["summary"] for r in rows] == ["twin/charges"] * 4
    assert [s.end_reason for s in summaries] == ["set down", "set down", "a new ladle came", "set down"]
    assert all(s.sample_count > 1000 and not s.inputs_missing for s in summaries)
    assert live.stderr.count("  charge ") == 4


def _charge(name: str, seed: int, c: float, mass: float) -> ChargeSpec:
    return ChargeSpec(name, seed, c, mass, (0, 10, 30, 90, 100, 105), (0, 0, 24, 88, 0, 0), lift_s=4.0,
                      set_down_s=4.0)


# three 2-minute charges, set down between them: charge 2 pours from about 140 s to 220 s of bag
KILL_SHIFT = ShiftSpec("kill_shift", 7, (_charge("k1", 21, 0.30, 330000.0), _charge("k2", 22, 0.35, 322000.0),
                                         _charge("k3", 23, 0.28, 334000.0)), hooks_only_s=(15.0, 15.0, 5.0))


def test_a_node_killed_in_the_second_charge_flags_that_charge_only(tmp_path: Path) -> None:
    """flow_node SIGKILLed mid-pour of the second charge (the launcher restarts it, it resumes
    from its checkpoint): that charge's summary says node_restarted, the first and the third do
    not, and the third's result equals the offline one."""
    bag = write_shift(KILL_SHIFT, PLANT, tmp_path)
    offline = json.loads(subprocess.run([*CLI, "replay", str(bag), "--offline", "--json"], capture_output=True,
                                        text=True, timeout=120, check=True).stdout)["charges"]
    ns = f"/kill_{uuid.uuid4().hex[:8]}"
    proc = subprocess.Popen([*CLI, "replay", str(bag), "--fast", "--time-step", "0.005", "--json", "--namespace", ns,
                             "--bag-namespace", "/", "--progress", "lines"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    lines = []
    for line in proc.stderr:  # --json: the progress goes to stderr
        lines.append(line)
        if line.startswith("replay: t = 170 s"):
            break
    pids = subprocess.run(["pgrep", "-f", f"ladle_twin_ros.nodes.flow_node.*__ns:={ns}"], capture_output=True,
                          text=True, check=False).stdout.split()
    assert pids, "flow_node not running"
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, "".join(lines) + stderr
    rows = json.loads(stdout)["charges"]
    assert [r["charge_id"] for r in rows] == [1, 2, 3] and all(r["summary"] == "twin/charges" for r in rows)
    assert [r["node_restarted"] for r in rows] == [False, True, False], rows
    assert "restarted nodes: {'flow_node': 1}" in stderr
    for row, off in zip(rows, offline, strict=True):
        assert row["initial_hm_kg"] == pytest.approx(off["initial_hm_kg"], rel=1e-9)
        # the resumed charge loses what its flow missed while down; the others are exact
        assert row["error_percent"] == pytest.approx(off["error_percent"], abs=0.5 if row["charge_id"] == 2 else 0.05)


# two charges: the first spliced into the second (the empty ladle at 88 deg, then the next one full
# and upright), the second tilted back and set down before the bag ends
RATE_SHIFT = ShiftSpec("rate_shift", 9, (
    ChargeSpec("r1", 31, 0.28, 329000.0, (0, 8, 25, 75), (0, 0, 24, 88), lift_s=3.0),
    ChargeSpec("r2", 32, 0.36, 324000.0, (0, 8, 25, 70, 76, 80), (0, 0, 24, 88, 0, 0), set_down_s=3.0)),
    hooks_only_s=(0.0, 6.0))


def test_a_shift_at_rate_20_follows_each_charge_on_the_wall_clock(tmp_path: Path) -> None:
    """--rate plays by the wall clock (no lockstep): the shift takes about a twentieth of its bag
    time, and each charge's summary, recorded and in --json, equals the offline result (angle
    mode does not depend on the pace)."""
    bag = write_shift(RATE_SHIFT, PLANT, tmp_path)
    offline = json.loads(subprocess.run([*CLI, "replay", str(bag), "--offline", "--json"], capture_output=True,
                                        text=True, timeout=120, check=True).stdout)["charges"]
    out = tmp_path / "rate"
    ns = f"/rate_{uuid.uuid4().hex[:8]}"
    proc = subprocess.run([*CLI, "replay", str(bag), "--rate", "20", "--time-step", "0.005", "--json", "--record", str(out),
                           "--namespace", ns, "--bag-namespace", "/"], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stderr.splitlines() if "through the DDS graph" in x)
    sim, wall = (float(x.split(" s")[0]) for x in line.split("replayed ")[1].split(" in "))
    # never ahead of the clock; behind it (a loaded machine) only when it says so
    assert sim > 160 and sim / 20 < wall, line
    assert wall < sim / 20 + 10 or "could not keep that pace" in proc.stderr, proc.stderr[-2000:]
    rows = json.loads(proc.stdout)["charges"]
    assert [r["charge_id"] for r in rows] == [1, 2] and all(r["summary"] == "twin/charges" for r in rows), rows
    for row, off in zip(rows, offline, strict=True):
        assert row["initial_hm_kg"] == pytest.approx(off["initial_hm_kg"], rel=1e-9)
        assert row["error_percent"] == pytest.approx(off["error_percent"], abs=0.05)
        assert row["optimum_c"] == pytest.approx(off["optimum_c"], abs=0.005)
        assert not (row["incomplete"] or row["inputs_missing"] or row["node_restarted"])
    reasons = [s.end_reason for s in _recorded(out, "twin/charges")]
    assert reasons == [off["end_reason"] for off in offline] == ["a new ladle came", "set down"]


def test_a_shift_in_hoist_mode_gives_each_ladle_a_crane_of_its_own(tmp_path: Path) -> None:
    """Hoist mode through the DDS graph: the crane model starts a fresh crane at each new ladle
    (here one spliced in at 88 deg): each charge's errors equal the offline ones within 1e-6
    points, and each equals its own bag's offline hoist-mode replay within 0.05 %; the set-down's fall is compared with nothing. The bag as the
    independent MCAP writer writes it (resolved names)."""
    bag = write_foreign_copy(write_shift(RATE_SHIFT, PLANT, tmp_path), tmp_path / "hoist_shift.mcap")
    hoist = ["--mode", "hoist", "--time-step", "0.005"]
    offline = json.loads(subprocess.run([*CLI, "replay", str(bag), "--offline", *hoist, "--json"],
                                        capture_output=True, text=True, timeout=120, check=True).stdout)["charges"]
    live = subprocess.run([*CLI, "replay", str(bag), "--fast", *hoist, "--json", "--namespace",
                           f"/hoist_{uuid.uuid4().hex[:8]}", "--bag-namespace", "/"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert live.returncode == 0, live.stderr[-3000:]
    rows = json.loads(live.stdout)["charges"]
    assert [r["end_reason"] for r in rows] == [o["end_reason"] for o in offline] == ["a new ladle came", "set down"]
    params = DEFAULTS.with_values("crane_model_node", time_step=0.005)
    for spec, row, off in zip(RATE_SHIFT.charges, rows, offline, strict=True):
        assert row["summary"] == "twin/charges" and not (row["incomplete"] or row["node_restarted"])
        assert row["initial_hm_kg"] == pytest.approx(off["initial_hm_kg"], rel=1e-9)
        for key in ("error_percent", "error_percent_first75"):  # the graph's run is the offline one
            assert row[key] == pytest.approx(off[key], abs=1e-6), (key, row, off)
        assert row["poured_hm_kg"] == pytest.approx(off["poured_hm_kg"], abs=1e-6 * off["initial_hm_kg"])
        ((_, alone),) = split_charges(read_charge(write_charge(spec, PLANT, tmp_path)), PLANT)
        own = replay_hoist(alone, PLANT, 0.32, params)
        assert off["error_percent"] == pytest.approx(own.error.error_percent, abs=0.05)
        assert off["error_percent_first75"] == pytest.approx(own.error.error_percent_first75, abs=0.05)
        assert 0.0 < off["error_percent"] < 3.0  # not a set-down's errors of up to 100 % a sample


JOIN_SPEC = ChargeSpec("join", 41, 0.32, 330000.0, (0, 5, 20, 80), (0, 0, 30, 88))


@pytest.mark.parametrize(("poured", "mode"), [(0.1, "angle"), (0.9, "angle"), (0.5, "hoist"), (None, "angle")],
                         ids=["0.1-angle", "0.9-angle", "0.5-hoist", "outage while weighing"])
def test_the_dds_graph_joins_a_charge_mid_pour(poured: float | None, mode: str, tmp_path: Path) -> None:
    """A recording begun at 10, 50 or 90 % of a pour (50 % in angle mode: through the OPC UA chain,
    test_shadow_e2e.py), or one whose inputs stop from 1 s to 8 s (the ladle upright, being
    weighed, then tilting: longer than the weighing window), the next ladle spliced in after it (as `ros2 bag
    record` started late writes a crane's day): the twin weighs the ladle where it stands, follows
    the rest of the pour and flags the charge in every output (`replay --json` live and offline,
    twin/charges), its errors those of what it saw, the graph's equal to the offline run's; the
    next charge is weighed upright, clean. In hoist mode the crane model takes the ladle over
    where its hooks' loads tell, and the lockstep makes the graph's run the offline one."""
    full = write_charge(JOIN_SPEC, PLANT, tmp_path)
    whole = replay_angle(read_charge(full), PLANT, 0.32)
    two, _ = write_foreign_shift([full, full], tmp_path / "two.mcap")
    if poured is None:
        bag = write_foreign_copy(two, tmp_path / "joined.mcap", outage_s=(1.0, 8.0))
    else:
        join = float(np.interp(poured, whole.curve.poured_mass / whole.initial_hm_mass, whole.curve.time))
        bag = write_foreign_copy(two, tmp_path / "joined.mcap", start_s=join)
    args = ["--c", "0.32", "--mode", mode, "--time-step", "0.005"][:None if mode == "hoist" else 4]
    offline = json.loads(subprocess.run([*CLI, "replay", str(bag), "--offline", "--json", *args],
                                        capture_output=True, text=True, timeout=120, check=True).stdout)
    out = tmp_path / "rec"
    history = tmp_path / "history.sqlite"
    live = subprocess.run([*CLI, "replay", str(bag), "--fast", "--json", *args[:4], "--time-step", "0.005",
                           "--record", str(out), "--namespace", f"/j_{uuid.uuid4().hex[:8]}",
                           "--bag-namespace", "/", "--history", str(history)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert live.returncode == 0, live.stdout + live.stderr[-3000:]
    (row, clean), (off, off_clean) = json.loads(live.stdout)["charges"], offline["charges"]
    with History(str(history)) as stored:  # the graph's charges, flagged as they are
        kept = stored.charges()
    assert [(k["source"], k["charge_index"], k["joined_mid_charge"]) for k in kept] == [("dds", 1, True), ("dds", 2, False)]
    assert [k["mean_error_percent"] for k in kept] == [row["error_percent"], clean["error_percent"]]
    assert row["joined_mid_charge"] and off["joined_mid_charge"] and row["summary"] == "twin/charges"
    assert not (clean["joined_mid_charge"] or off_clean["joined_mid_charge"])
    assert clean["initial_hm_kg"] == pytest.approx(whole.initial_hm_mass, rel=1e-9)
    assert clean["error_percent"] == pytest.approx(off_clean["error_percent"] if mode == "hoist" else
                                                   whole.error.error_percent, abs=1e-4 if mode == "hoist" else 0.05)
    assert not (row["incomplete"] or row["inputs_missing"] or row["node_restarted"])  # 7 s < max_gap
    if poured is None:  # weighed where it stood after the outage, tilted but not yet pouring
        assert row["initial_hm_kg"] == pytest.approx(whole.initial_hm_mass, rel=0.01)
    else:  # the HM left when it was weighed, after the recording began
        assert row["initial_hm_kg"] < float(np.interp(row["start_s"], whole.curve.time, whole.curve.hm_mass))
    assert row["initial_hm_kg"] == pytest.approx(off["initial_hm_kg"], rel=1e-9)
    for key in ("error_percent", "error_percent_first75"):
        assert row[key] == pytest.approx(off[key], abs=0.05 if mode == "angle" else 1e-3), (key, row, off)
    if mode == "hoist":  # the lockstep: the graph's pour is the in-process run's, to 1e-6 of the charge
        record = read_charge(bag)
        params = DEFAULTS.with_values("crane_model_node", time_step=0.005)
        curve = replay_hoist_charges(record, split_charges(record, PLANT), PLANT, 0.32, params)[0].curve
        pours = [p for p in _recorded(out, "twin/pour") if p.charge_id == 1]
        stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in pours])
        kept = stamps <= curve.time[-1] + 1e-6
        assert np.max(np.abs(stamps[kept][:curve.time.size] - curve.time)) < 1e-6
        remaining = np.array([p.remaining_mass for p in pours])[kept][:curve.time.size]
        assert np.max(np.abs(remaining - curve.hm_mass)) < 1e-6 * row["initial_hm_kg"]
        # poured by the last load cells compared, though the crane drains on to the next hook
        assert row["poured_hm_kg"] == pytest.approx(off["poured_hm_kg"], abs=1e-6 * row["initial_hm_kg"])
    assert row["error_percent"] < (2.0 if mode == "angle" else 0.5), row  # what it saw, not a charge it joined late
    summary = _recorded(out, "twin/charges")[0]
    assert summary.joined_mid_charge and summary.initial_mass == pytest.approx(row["initial_hm_kg"])
    assert [p.joined_mid_charge for p in _recorded(out, "twin/pour") if p.charge_id == 1] == \
        [True] * sum(p.charge_id == 1 for p in _recorded(out, "twin/pour"))
