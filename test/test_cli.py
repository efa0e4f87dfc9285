"""`ladle-twin` end to end on the shipped sample bags (real bags, real processes)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import yaml
from asyncua.client.client import Client
from helpers.corrupt import write_damaged, write_modified
from helpers.ports import free_port
from rosbags.rosbag2 import Reader

from ladle_twin_ros.io.bag import read_messages
from ladle_twin_ros.opcua.certs import make_trial_certificates
from ladle_twin_ros.opcua.plc_tags import load_plc_config
from ladle_twin_ros.resources import bag_path, config_path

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
    # the last tonne still drains at 88 deg when the bag ends (as in the bag's truth)
    assert pour[-1].remaining_mass < 0.005 * pour[-1].initial_mass
    _no_flow_beyond_the_pours_own(pour)
    assert comp[-1].pouring_started and not math.isnan(comp[-1].mean_error_percent)
    # every field as the live flow node fills it: liquid above the lip, its head and chord
    pouring = [p for p in pour if p.pouring]
    assert pouring and all(p.volume_above_lip > 0 and p.head > 0 and p.lip_chord > 0 for p in pouring)
    assert all(math.isfinite(p.head) and math.isfinite(p.lip_chord) for p in pour)


def _no_flow_beyond_the_pours_own(pour: list[Any]) -> None:
    """No impossible PourRate: towards the empty angle (84.7 deg) the last tonnes drain no faster
    than the pour ran while the head was a slab's (below 80 deg), and never beyond 5 t/s."""
    during = max(p.mass_flow_rate for p in pour if p.tilt_angle < math.radians(80.0))
    highest = max(p.mass_flow_rate for p in pour)
    assert highest <= 1.01 * during and highest < 5000.0, (highest, during)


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


# --- bad input is refused before anything runs: one line, exit 2 ----------------------------

def _one_line_exit_2(proc: subprocess.CompletedProcess[str], pattern: str) -> None:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert re.search(pattern, lines[0]), lines[0]


@pytest.fixture(scope="module")
def unusable(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("unusable")
    src = bag_path("charge_1")

    def negative_cells(topic: str, msg: Any) -> None:
        if topic.endswith("load_cells"):
            msg.main_hoist_kg, msg.aux_hoist_kg = -msg.main_hoist_kg, -msg.aux_hoist_kg

    def huge_angles(topic: str, msg: Any) -> None:
        if topic.endswith("ladle_angle"):
            msg.angle = 1e9

    def nan_angles(topic: str, msg: Any) -> None:
        if topic.endswith("ladle_angle"):
            msg.angle = math.nan

    def degrees(topic: str, msg: Any) -> None:
        if topic.endswith("ladle_angle"):
            msg.angle = math.degrees(msg.angle)

    return {name: write_modified(src, folder / name, change) for name, change in
            (("negative_cells", negative_cells), ("huge_angles", huge_angles), ("nan_angles", nan_angles),
             ("degrees", degrees))}


@pytest.mark.parametrize("pace", ["--offline", "--fast"])
def test_unusable_bags_are_refused_up_front(unusable: dict[str, Path], pace: str) -> None:
    """The live graph applies the offline rules before any node starts (no 30-100 s run)."""
    _one_line_exit_2(_run("replay", str(unusable["negative_cells"]), pace),
                     r"load cells' first 5 s weighed -\d+\.\d t of hot metal, outside")
    _one_line_exit_2(_run("replay", str(unusable["nan_angles"]), pace),
                     r"angle mode needs at least 2 usable samples on /crane/ladle_angle, the bag has 0 "
                     r"\(dropped: \{'crane/ladle_angle:non_finite': 151\}\)")
    _one_line_exit_2(_run("replay", str(unusable["huge_angles"]), pace),
                     r"(\d+) of \1 tilt samples \(crane/ladle_angle\) lie outside the crane's range .* up to 1e\+09 "
                     r"rad: check")
    # a tilt recorded in degrees: said as such, not blamed on the load cells ("never falls")
    for command in (["replay", str(unusable["degrees"]), pace], ["calibrate", str(unusable["degrees"])]):
        _one_line_exit_2(_run(*command), r"145 of 15\d tilt samples .* up to 88\.\d+ rad \(in degrees\? the "
                         r"contract is radians, REP-103\)")


def test_bad_configs_are_refused_before_nodes_start(tmp_path: Path) -> None:
    bag = str(bag_path("charge_1"))
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("a: [unclosed\n")
    wrong_params = tmp_path / "wrong.yaml"
    wrong_params.write_text("flow_node:\n  mode: angle\n")
    negative = tmp_path / "negative_density.yaml"
    from ladle_twin_ros.resources import config_path

    negative.write_text(config_path("reference_plant.yaml").read_text().replace("hm_density: 6900.0",
                                                                                 "hm_density: -6900.0"))
    assert "hm_density: -6900" in negative.read_text()
    for command in ("replay", "run"):
        target = [bag, "--fast"] if command == "replay" else []
        _one_line_exit_2(_run("--plant", str(bad_yaml), command, *target), r"not valid YAML")
        _one_line_exit_2(_run("--plant", str(negative), command, *target), r"hm_density")
        _one_line_exit_2(_run(command, *target, "--params", str(bad_yaml)), r"--params file is not valid YAML")
        _one_line_exit_2(_run(command, *target, "--params", str(wrong_params)), r"ros__parameters")
    _one_line_exit_2(_run("replay", bag, "--fast", "--time-step", "0.1"), r"time_step must be in")
    _one_line_exit_2(_run("replay", bag, "--offline", "--time-step", "0.002"), r"applies to --mode hoist")
    bad_ns = _run("replay", bag, "--fast", "--namespace", "/9bad")  # argparse: usage, then the error
    assert bad_ns.returncode == 2 and "not a valid ROS namespace" in bad_ns.stderr.splitlines()[-1]
    assert "Traceback" not in bad_ns.stderr


def test_outputs_are_checked_before_the_work(tmp_path: Path) -> None:
    existing = tmp_path / "existing"
    existing.mkdir()
    _one_line_exit_2(_run("replay", str(bag_path("charge_1")), "--offline", "--record", str(existing)),
                     r"--record .* exists")
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    _one_line_exit_2(_run("report", str(bag_path("charge_1")), "--out", str(a_file)), r"is a file")


def test_report_names_bags_of_the_same_name_apart(tmp_path: Path) -> None:
    for folder in ("site_a", "site_b"):
        shutil.copytree(bag_path("charge_1" if folder == "site_a" else "charge_2"), tmp_path / folder / "charge")
    out = tmp_path / "report"
    proc = _run("report", str(tmp_path / "site_a" / "charge"), str(tmp_path / "site_b" / "charge"),
                "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    table = (out / "report.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| site_")]
    assert [r.split("|")[1].strip() for r in rows] == ["site_a_charge", "site_b_charge"], table
    # own rows: each bag's ladle and best c
    assert [r.split("|")[2].strip() for r in rows] == ["L04", "L07"]
    assert rows[0].split("|")[3].strip() == "0.3" and rows[1].split("|")[3].strip() == "0.4"
    assert (out / "site_a_charge_fig14.png").is_file() and (out / "site_b_charge_fig14.png").is_file()


@pytest.mark.parametrize(("sig", "code", "said"), [(signal.SIGINT, 130, "interrupted"),
                                                   (signal.SIGTERM, 143, "stopped (SIGTERM)")])
def test_a_stop_during_a_recorded_fast_replay(tmp_path: Path, sig: int, code: int, said: str) -> None:
    """Ctrl-C, and SIGTERM (what systemd, docker and `timeout` send), are normal stops: exit 130
    / 143 as a shell reports them, one line, no traceback, the bag so far readable, and the
    graph's nodes gone when the command is."""
    out = tmp_path / "rec"
    ns = f"/int_{uuid.uuid4().hex[:8]}"
    proc = subprocess.Popen([*CLI, "replay", str(bag_path("charge_1")), "--fast", "--record", str(out),
                             "--namespace", ns, "--bag-namespace", "/", "--progress", "lines"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("replay: t = 20 s"):
            proc.send_signal(sig)
            break
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, (stdout, stderr)
    assert "Traceback" not in stderr and f"ladle-twin replay: {said}" in stderr, stderr
    left = subprocess.run(["pgrep", "-f", f"__ns:={ns}"], capture_output=True, text=True, check=False).stdout
    assert not left.strip(), f"nodes outlived the replay: {left}"
    with Reader(out) as bag:  # closed: rosbags opens it as it is, no salvage
        assert bag.message_count > 0
    pours = [m for m in read_messages(out) if m.topic.endswith("/twin/pour")]
    assert pours, "nothing recorded before the stop"


@pytest.mark.parametrize(("sig", "code", "said"), [(signal.SIGINT, 130, "interrupted"),
                                                   (signal.SIGTERM, 143, "stopped (SIGTERM)")])
def test_plc_sim_stops_at_once_with_a_client_subscribed(tmp_path: Path, sig: int, code: int, said: str) -> None:
    """plc-sim playing to a client subscribed to every tag gets Ctrl-C or SIGTERM: the stop is
    taken at one of its awaits (never inside asyncua's dispatch of a write, where its shutdown
    could then wait for ever), the server closed, exit 130 / 143 in one line within seconds."""
    config = load_plc_config(config_path("plc_reference.yaml"))
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/ladle_twin/plc"
    (tmp_path / "plc.yaml").write_text(yaml.safe_dump({**yaml.safe_load(config_path("plc_reference.yaml").read_text()),
                                                       "endpoint": endpoint}))
    sim = subprocess.Popen([*CLI, "plc-sim", str(bag_path("charge_1")), "--plc-config", str(tmp_path / "plc.yaml"),
                            "--rate", "5", "--start-in", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    assert sim.stdout is not None and "serving" in sim.stdout.readline()
    notified: list[Any] = []

    class Handler:
        def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
            notified.append(val)

    async def subscribe_then_stop() -> float:
        client = Client(endpoint)
        await client.connect()
        try:
            sub = await client.create_subscription(20, Handler())
            await sub.subscribe_data_change([client.get_node(tag.node_id) for tag in config.tags])
            deadline = time.monotonic() + 60
            while len(notified) < 50:
                assert time.monotonic() < deadline, f"{len(notified)} notifications"
                await asyncio.sleep(0.05)
            sim.send_signal(sig)
            sent = time.monotonic()
            await asyncio.to_thread(sim.wait, 30)
            return time.monotonic() - sent
        finally:
            with contextlib.suppress(Exception):
                await client.disconnect()
    try:
        took = asyncio.run(subscribe_then_stop())
        _, stderr = sim.communicate(timeout=10)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert sim.returncode == code, stderr
    assert "Traceback" not in stderr and f"ladle-twin plc-sim: {said}" in stderr, stderr
    assert took < 10.0


def test_demo_end_to_end(tmp_path: Path) -> None:
    """`make demo`'s job: the DDS replay of charge_1 recorded, calibration and report of every
    sample charge (the three bags and the shift's four: a panel each, the shift's table)."""
    out = tmp_path / "demo"
    proc = _run("demo", "--out", str(out))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    pours = [m for m in read_messages(out / "charge_1_twin") if m.topic == "/twin/pour"]
    assert pours and pours[-1].message.remaining_mass < 0.01 * pours[-1].message.initial_mass
    _no_flow_beyond_the_pours_own([m.message for m in pours])
    rows = [line for line in (out / "report.md").read_text().splitlines() if line.startswith("| charge_")]
    assert len(rows) == 3
    assert all((out / f"charge_{k}_fig14.png").stat().st_size > 10_000 for k in (1, 2, 3))
    assert all((out / f"shift_1_charge_{k}_fig14.png").stat().st_size > 10_000 for k in (1, 2, 3, 4))
    table = (out / "report.md").read_text()
    assert "## shift_1: 4 charges" in table and table.count("| shift_1_charge_") == 8 and "shift mean" in table
    assert "shift_1 charge 4 (ladle L07): at c = 0.32" in proc.stdout and "true c of this synthetic charge 0.35" in proc.stdout
    # the sample charges in an SQLite history, a line per ladle: L04 poured charge_1, charge_3 and the
    # shift's third
    assert (out / "history.sqlite").is_file() and "history: 7 charges stored in" in proc.stderr
    ladles = [line.strip() for line in proc.stdout.splitlines() if line.strip().startswith("ladle L")]
    assert [line.split(":")[0] for line in ladles] == ["ladle L02", "ladle L04", "ladle L05", "ladle L07"]
    assert ladles[1].startswith("ladle L04: 3 charges, latest c 0.25")
    # and the report's campaign page from it
    assert "## Campaign: c per ladle" in table and (out / "campaign.png").stat().st_size > 10_000
    assert "| L04 | 3 |" in table


def test_a_bug_is_not_reported_as_bad_input(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """The project's checks raise InputError (exit 2, one line); any other ValueError is a bug:
    exit 1 with its traceback, not a message blaming the user's input."""
    from ladle_twin_ros import cli
    from ladle_twin_ros.cli import offline
    from ladle_twin_ros.core.validation import InputError

    def broken(_args: object) -> int:
        return int("not a number")  # a ValueError no check of this project raised

    def refused(_args: object) -> int:
        raise InputError("--c must be in (0, 1]")

    monkeypatch.setattr(offline, "cmd_calibrate", broken)
    assert cli.main(["calibrate", str(bag_path("charge_1"))]) == 1
    err = capsys.readouterr().err
    assert "internal error" in err and "Traceback" in err and "invalid literal" in err
    monkeypatch.setattr(offline, "cmd_calibrate", refused)
    assert cli.main(["calibrate", str(bag_path("charge_1"))]) == 2
    assert capsys.readouterr().err == "error: --c must be in (0, 1]\n"


def test_the_plant_deployment_options_are_checked_before_nodes_start() -> None:
    """run --nodes, replay --attach and serve refuse what cannot work, in one line (exit 2)."""
    cases = {
        ("run", "--nodes", "crane_model_node,pump_node"): "unknown node pump_node",
        ("run", "--nodes", ""): "starts none of the twin's nodes",
        ("replay", str(bag_path("charge_1")), "--attach", "--c", "0.3"): "--c would not reach its nodes",
        ("serve",): "give --hmi-config, --foxglove or both",
        ("serve", "--foxglove", "--cranes", "/crane1,/9bad"): "not a valid ROS namespace",
    }
    for args, message in cases.items():
        proc = _run(*args)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, (args, proc.stderr)


def test_a_replay_domain_takes_the_shipped_fast_dds_discovery_profile_unless_one_is_set(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """isolate(): the replay's own domain, localhost discovery, and the shipped Fast DDS profile
    (an announcement every 0.5 s: its graph is up in about 1 s, not 3.5 s); a profile the
    environment names is left alone."""
    import xml.etree.ElementTree as ET

    from ladle_twin_ros.graph.domains import FASTDDS_PROFILE_VARIABLES, isolate

    for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", *FASTDDS_PROFILE_VARIABLES):
        monkeypatch.delenv(name, raising=False)
    assert "ROS domain 17 of its own" in isolate(17)
    assert (os.environ["ROS_DOMAIN_ID"], os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]) == ("17", "LOCALHOST")
    profile = Path(os.environ[FASTDDS_PROFILE_VARIABLES[0]])
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    lease = ET.parse(profile).getroot().find(".//f:participant[@is_default_profile='true']//f:leaseAnnouncement", ns)
    assert lease is not None
    assert int(lease.findtext("f:sec", "0", ns)) + int(lease.findtext("f:nanosec", "0", ns)) * 1e-9 == pytest.approx(0.5)
    monkeypatch.delenv(FASTDDS_PROFILE_VARIABLES[0])
    monkeypatch.setenv(FASTDDS_PROFILE_VARIABLES[1], "/etc/plant/fastdds.xml")
    isolate(17)
    assert FASTDDS_PROFILE_VARIABLES[0] not in os.environ
    assert os.environ[FASTDDS_PROFILE_VARIABLES[1]] == "/etc/plant/fastdds.xml"


# --- a port in use is a configuration error: one line, exit 2, at once -----------------------

@pytest.fixture
def taken_port() -> Any:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


def test_a_plc_sim_on_a_port_in_use_says_so_in_one_line(tmp_path: Path, taken_port: int) -> None:
    plc = yaml.safe_load(config_path("plc_reference.yaml").read_text())
    plc["endpoint"] = f"opc.tcp://127.0.0.1:{taken_port}/ladle_twin/plc"
    (tmp_path / "plc.yaml").write_text(yaml.safe_dump(plc))
    proc = _run("plc-sim", str(bag_path("charge_1")), "--plc-config", str(tmp_path / "plc.yaml"))
    _one_line_exit_2(proc, rf"{taken_port}.*address already in use.*set another endpoint")
    assert "serving" not in proc.stdout


@pytest.mark.parametrize("server", ["hmi", "foxglove"])
def test_a_server_node_on_a_port_in_use_stops_the_twin_at_once(tmp_path: Path, taken_port: int,
                                                               server: str) -> None:
    """The HMI's or Foxglove's port held by another program: the node says so in one line, is not
    restarted (no restart frees a port), and `serve` ends at once with exit 2 and that line."""
    if server == "hmi":
        certs = make_trial_certificates(tmp_path / "certs")
        hmi = yaml.safe_load(config_path("hmi_reference.yaml").read_text())
        hmi["endpoint"] = f"opc.tcp://127.0.0.1:{taken_port}/ladle_twin/hmi"
        hmi["security"].update(certificate=str(certs.server_certificate), private_key=str(certs.server_private_key),
                               trusted_clients=str(certs.trusted_clients))
        (tmp_path / "hmi.yaml").write_text(yaml.safe_dump(hmi))
        args = ["--hmi-config", str(tmp_path / "hmi.yaml")]
    else:
        args = ["--foxglove", str(taken_port)]
    logs = tmp_path / "logs"
    proc = subprocess.run([*CLI, "serve", *args, "--log-dir", str(logs)], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + "".join(f.read_text() for f in logs.iterdir())
    error = proc.stderr.strip().splitlines()[-1]
    assert error.startswith("error: ladle-twin serve: ") and str(taken_port) in error and "in use" in error, error
    assert "restarting" not in proc.stderr, proc.stderr


def test_a_salvaged_half_charge_is_flagged_in_every_output(tmp_path: Path) -> None:
    """A recording cut at half its bytes (a crash mid-pour): salvaged with a warning, and every
    command that reads it says the charge is incomplete: calibrate (text and --json), report, and
    the offline replay (text and --json); a whole charge says nothing of the kind."""
    cut = tmp_path / "cut"
    cut.mkdir()
    data = next(bag_path("charge_1").glob("*.mcap")).read_bytes()
    (cut / "cut.mcap").write_bytes(data[: len(data) // 2])
    text = _run("calibrate", str(cut))
    assert text.returncode == 0, text.stderr
    assert "incomplete: the record ends mid-pour" in text.stdout, text.stdout
    assert "incomplete" not in _run("calibrate", str(bag_path("charge_2"))).stdout
    calibrated = json.loads(_run("calibrate", str(cut), "--json").stdout)["bags"][str(cut)]
    assert calibrated["incomplete"] is True and calibrated["charges"][0]["incomplete"] is True
    offline = _run("replay", str(cut), "--offline")
    assert offline.returncode == 0 and "incomplete: the record ends mid-pour" in offline.stdout, offline.stdout
    rows = json.loads(_run("replay", str(cut), "--offline", "--json").stdout)
    assert rows["valid"] is True and rows["charges"][0]["incomplete"] is True
    out = tmp_path / "report"
    assert _run("report", str(cut), "--out", str(out)).returncode == 0
    assert "incomplete: the record ends mid-pour" in (out / "report.md").read_text()


def test_a_disk_full_while_recording_is_one_line(tmp_path: Path) -> None:
    """The recording's disk fills up mid-replay (a 300 kB tmpfs the test mounts): one line naming
    the cause, exit 1, no traceback, the nodes stopped."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)], capture_output=True,
                      check=False).returncode != 0:
        pytest.skip("mounting a tmpfs needs root")
    try:
        ns = f"/full_{uuid.uuid4().hex[:8]}"
        proc = subprocess.run([*CLI, "replay", str(bag_path("charge_1")), "--fast", "--record", str(disk / "rec"),
                               "--namespace", ns, "--bag-namespace", "/"], capture_output=True, text=True,
                              timeout=300, check=False)
    finally:
        subprocess.run(["umount", str(disk)], check=False)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    errors = [line for line in proc.stderr.splitlines() if not line.startswith(("[", "pybullet build"))]
    assert errors == ["error: ladle-twin replay: [Errno 28] No space left on device"], proc.stderr
    left = subprocess.run(["pgrep", "-f", f"__ns:={ns}"], capture_output=True, text=True, check=False).stdout
    assert not left.strip(), f"nodes outlived the replay: {left}"
