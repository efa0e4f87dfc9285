"""Bags this project did not write: the independent MCAP writer with resolved and namespaced
names, a sqlite3 conversion of it, this project's older relative names; and bags that are not
charges (no inputs, truncated, corrupt), for every command that reads a bag."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from helpers.foreign_bag import write_foreign_copy
from rosbags.convert import convert

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.bag import BagWriter, bag_topics, read_messages
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.pipeline import replay_angle
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
SPEC = ChargeSpec("foreign_charge", 31, 0.33, 329000.0, (0, 5, 18, 70), (0, 0, 24, 88))
ERROR_LINE = re.compile(r"error % over the pour: ([0-9.]+)\s+first 75 %: ([0-9.]+)")


def _run(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, check=False)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("foreign")
    own = write_charge(SPEC, load_plant(), folder)
    relative = folder / "relative"  # this project's older convention
    with BagWriter(relative) as writer:
        for item in read_messages(own):
            writer.write(item.topic.lstrip("/"), item.msgtype, item.stamp_ns, item.message)
    independent = write_foreign_copy(own, folder / "independent.mcap")
    namespaced = write_foreign_copy(own, folder / "crane2.mcap", namespace="/crane2", seed=1)
    sqlite = folder / "independent_sqlite3"
    convert([independent], sqlite, "sqlite3", 9, None, "file", None, None, [], [], [], [])
    return {"own": own, "relative": relative, "independent": independent, "namespaced": namespaced,
            "sqlite3": sqlite}


def test_the_copies_are_what_they_claim(bags: dict[str, Path]) -> None:
    assert set(bag_topics(bags["own"])) == {"/crane/hoist_cmd", "/crane/load_cells", "/crane/ladle_angle"}
    assert set(bag_topics(bags["relative"])) == {"crane/hoist_cmd", "crane/load_cells", "crane/ladle_angle"}
    assert set(bag_topics(bags["namespaced"])) == {"/crane2/crane/hoist_cmd", "/crane2/crane/load_cells",
                                                   "/crane2/crane/ladle_angle"}
    assert (bags["sqlite3"] / "metadata.yaml").read_text().count("sqlite3") >= 1
    stamps = [m.stamp_ns for m in read_messages(bags["independent"])]
    assert stamps == sorted(stamps)
    own_stamps = [m.stamp_ns for m in read_messages(bags["own"])]
    assert stamps != own_stamps  # receive-time log stamps, not the header stamps


@pytest.mark.parametrize("name", ["relative", "independent", "sqlite3", "namespaced"])
def test_every_copy_reads_as_the_same_charge(bags: dict[str, Path], name: str) -> None:
    want = read_charge(bags["own"])
    got = read_charge(bags[name], "/crane2" if name == "namespaced" else "")
    for field in ("angle", "main_hoist_kg", "aux_hoist_kg", "hoist"):
        np.testing.assert_allclose(getattr(got, field), getattr(want, field), rtol=0, atol=1e-9)
    # header stamps pass unchanged, except a zero stamp ("not set" in ROS), which falls back to
    # the log time: the receive time of the independent writer's copies
    for field in ("angle_time", "cells_time", "hoist_time"):
        delta = np.abs(getattr(got, field) - getattr(want, field))
        assert np.all(delta[1:] < 1e-9) and delta[0] < 0.005, (field, delta[:3])


@pytest.mark.parametrize("name", ["relative", "independent", "sqlite3", "namespaced"])
def test_offline_replay_of_every_copy(bags: dict[str, Path], name: str) -> None:
    extra = ("--namespace", "/crane2") if name == "namespaced" else ()
    got, want = (_run("replay", str(bags[n]), "--offline", *extra if n == name else ()) for n in (name, "own"))
    assert got.returncode == 0 and want.returncode == 0, got.stderr + want.stderr
    g, w = ERROR_LINE.search(got.stdout), ERROR_LINE.search(want.stdout)
    assert g and w and g.groups() == w.groups(), (got.stdout, want.stdout)


def test_calibrate_and_report_a_namespaced_bag(bags: dict[str, Path], tmp_path: Path) -> None:
    got = _run("calibrate", str(bags["namespaced"]), "--namespace", "/crane2", "--json")
    want = _run("calibrate", str(bags["own"]), "--json")
    assert got.returncode == 0, got.stderr
    g = json.loads(got.stdout)["bags"][str(bags["namespaced"])]
    w = json.loads(want.stdout)["bags"][str(bags["own"])]
    assert g["optimum_c"] == pytest.approx(w["optimum_c"], abs=1e-3)  # the optimiser's xatol
    assert g["optimum_c"] == pytest.approx(SPEC.c, abs=0.01)
    report = _run("report", str(bags["namespaced"]), "--namespace", "/crane2", "--out", str(tmp_path / "rep"))
    assert report.returncode == 0, report.stderr
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "crane2_fig14.png").is_file()


def test_dds_replay_of_a_namespaced_independent_bag(bags: dict[str, Path], tmp_path: Path) -> None:
    """Through the live graph in the bag's namespace: recorded under resolved names, the same
    result as the offline pipeline."""
    ns = f"/crane2_{uuid.uuid4().hex[:8]}"
    bag = write_foreign_copy(bags["own"], tmp_path / "ns.mcap", namespace=ns, seed=2)
    out = tmp_path / "recorded"
    proc = _run("replay", str(bag), "--fast", "--time-step", "0.005", "--namespace", ns,
                "--record", str(out))  # angle mode: the crane step leaves the result alone
    assert proc.returncode == 0, proc.stdout + proc.stderr
    topics = set(bag_topics(out))
    assert {f"{ns}/twin/pour", f"{ns}/twin/weight_comparison", f"{ns}/twin/joint_states",
            f"{ns}/twin/friction", f"{ns}/diagnostics"} == topics
    last = [m.message for m in read_messages(out, {f"{ns}/twin/weight_comparison"})][-1]
    offline = replay_angle(read_charge(bags["own"]), load_plant(), 0.32)
    assert last.mean_error_percent == pytest.approx(offline.error.error_percent, abs=0.05)


# --- bags that are not charges: one line, exit 2, for every command -------------------------

@pytest.fixture(scope="module")
def bad_bags(bags: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("bad")
    chatter = write_foreign_copy(bags["own"], folder / "chatter.mcap",
                                 drop_topics=("crane/hoist_cmd", "crane/load_cells", "crane/ladle_angle"),
                                 extra=[("/chatter", "std_msgs/msg/String", "string data\n", {"data": "hi"})])
    data = bags["independent"].read_bytes()
    truncated = folder / "truncated.mcap"
    truncated.write_bytes(data[: len(data) // 2])
    corrupt = bytearray(data)
    middle = len(corrupt) // 2
    corrupt[middle: middle + 64] = bytes(b ^ 0xFF for b in corrupt[middle: middle + 64])
    (folder / "corrupt.mcap").write_bytes(bytes(corrupt))
    return {"no_inputs": chatter, "truncated": truncated, "corrupt": folder / "corrupt.mcap"}


COMMANDS = {
    "replay --offline": ("replay", "{bag}", "--offline"),
    "replay --fast": ("replay", "{bag}", "--fast"),
    "calibrate": ("calibrate", "{bag}"),
    "report": ("report", "{bag}", "--out", "{out}"),
    "plc-sim": ("plc-sim", "{bag}", "--endpoint", "opc.tcp://127.0.0.1:1/never"),
}
EXPECTED = {"no_inputs": r"needs /crane/hoist_cmd, /crane/load_cells, /crane/ladle_angle; it has "
                         r"/chatter \(std_msgs/msg/String\)",
            "truncated": r"truncated MCAP .* without one complete chunk",
            "corrupt": r"corrupt bag"}


@pytest.mark.parametrize("kind", sorted(EXPECTED))
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_bag_that_is_no_charge_gets_one_line(bad_bags: dict[str, Path], tmp_path: Path, kind: str,
                                               command: str) -> None:
    args = [a.format(bag=bad_bags[kind], out=tmp_path / "out") for a in COMMANDS[command]]
    proc = _run(*args, timeout=60)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert re.search(EXPECTED[kind], lines[0]), lines[0]
    assert not (tmp_path / "out").exists()  # nothing left behind by a command that failed


def test_a_ladle_tracking_of_another_type_and_unstamped_names_the_charge(bags: dict[str, Path],
                                                                         tmp_path: Path) -> None:
    """A plant's own ladle-tracking message (another package, a field more, header stamp 0) in a
    bag of the independent writer: the charge takes its ladle (stamped by its log time, the bag's
    start); ids that cannot be one (a control character) are dropped and counted."""
    tracking = "\n".join(["std_msgs/Header header", "string ladle_id", "string heat_id", "uint32 car_number",
                          "=" * 80, "MSG: std_msgs/Header", "builtin_interfaces/Time stamp", "string frame_id",
                          "=" * 80, "MSG: builtin_interfaces/Time", "int32 sec", "uint32 nanosec"])

    def said(ladle: str) -> tuple[str, str, str, dict[str, object]]:
        return ("/crane/ladle_id", "plant_msgs/msg/LadleTracking", tracking,
                {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "ladle_id": ladle,
                 "heat_id": "H26-0099", "car_number": 3})

    bag = write_foreign_copy(bags["own"], tmp_path / "tracked.mcap", extra=[said("L\x0121"), said(" L21 ")])
    record = read_charge(bag)
    assert [i.ladle_id for _, i in record.identities] == ["L21"]
    assert record.rejected == {"crane/ladle_id:bad_ladle_id": 1}
    proc = _run("replay", str(bag), "--offline", "--json")
    assert proc.returncode == 0, proc.stderr
    (row,) = json.loads(proc.stdout)["charges"]
    assert (row["ladle_id"], row["heat_id"]) == ("L21", "H26-0099")
