"""PLC side: the tag map, and plc-sim -> plc_bridge_node over real OPC UA (asyncua) on loopback."""

from __future__ import annotations

import math
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from helpers.ports import free_port
from ladle_twin_msgs.msg import HoistCommand, LadleIdentity, LoadCells

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import WRITER_QOS
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.opcua.certs import PLC_BRIDGE_URI, write_certificate_pair
from ladle_twin_ros.opcua.plc_client import Backoff
from ladle_twin_ros.opcua.plc_tags import MessageAssembler, PlcSample, load_plc_config, plc_config_from_dict
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import LADLE_ID_TOPIC

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]


def _reference_tree() -> dict[str, Any]:
    tree: dict[str, Any] = yaml.safe_load(config_path("plc_reference.yaml").read_text())
    return tree


def test_assembler_waits_for_every_field_and_drops_bad_values() -> None:
    config = load_plc_config(config_path("plc_reference.yaml"))
    asm = MessageAssembler(config.tags)
    assert asm.update("ns=2;s=Crane.MainHoist.Load_t", 400.0, 1.0) == []
    assert asm.flush() == []  # aux load not yet received: nothing complete to send
    assert asm.update("ns=2;s=Crane.AuxHoist.Load_t", 12.5, 1.1) == []
    assert asm.flush() == [PlcSample("load_cells", {"main_hoist_kg": 400000.0, "aux_hoist_kg": 12500.0}, 1.1)]
    for raw, kind in ((math.nan, "non_finite"), ("7", "wrong_type"), (True, "wrong_type"),
                      (5000.0, "out_of_range")):
        with pytest.raises(ValueError, match=kind):
            asm.update("ns=2;s=Crane.AuxHoist.Load_t", raw, 1.2)
    assert asm.flush() == []  # a bad value opens no sample
    with pytest.raises(ValueError, match="unknown_tag"):
        asm.update("ns=2;s=Nope", 1.0)
    asm.reset()  # reconnection: nothing old may be re-sent
    assert asm.update("ns=2;s=Crane.MainHoist.Load_t", 401.0, 2.0) == []
    assert asm.update("ns=2;s=Crane.MainTrolley.Speed_mm_s", 100.0, 2.0) == []
    assert asm.flush() == []


def test_the_ladle_trackings_text_tags_make_one_identity_per_change() -> None:
    """Ladle and heat written together (one stamp): one identity; the ladle alone (the heat
    unchanged, or not mapped): the identity with the heat kept, or empty; text that cannot be an
    id, or a number, is dropped and counted."""
    config = load_plc_config(config_path("plc_reference.yaml"))
    ladle, heat = "ns=2;s=Ladle.Id", "ns=2;s=Ladle.HeatId"
    asm = MessageAssembler(config.tags, window=0.005)
    assert asm.update(ladle, " L04 ", 10.0) == []
    assert asm.update(heat, "H26-1", 10.0) == [PlcSample("ladle_id", {"ladle_id": "L04", "heat_id": "H26-1"}, 10.0)]
    assert asm.update(ladle, "L07", 500.0) == [] and asm.end_batch() == []
    assert asm.flush() == [PlcSample("ladle_id", {"ladle_id": "L07", "heat_id": "H26-1"}, 500.0)]
    for raw, kind in ((7.0, "wrong_type"), ("L0\x07", "bad_ladle_id"), ("x" * 201, "bad_ladle_id")):
        with pytest.raises(ValueError, match=kind):
            asm.update(ladle, raw, 600.0)
    with pytest.raises(ValueError, match="wrong_type"):
        asm.update("ns=2;s=Crane.AuxHoist.Load_t", "12.5", 600.0)
    only_ladle = MessageAssembler(tuple(t for t in config.tags if t.node_id != heat))
    assert only_ladle.update(ladle, "L09", 1.0) == [PlcSample("ladle_id", {"ladle_id": "L09", "heat_id": ""}, 1.0)]


def test_assembler_sends_one_message_per_plc_sample() -> None:
    """Both load cells change at each PLC sample: one message with both new values, never one
    with the new main and the old aux value."""
    asm = MessageAssembler(load_plc_config(config_path("plc_reference.yaml")).tags)
    main, aux = "ns=2;s=Crane.MainHoist.Load_t", "ns=2;s=Crane.AuxHoist.Load_t"
    sent = []
    for k in range(3):  # three samples in one batch, as a lagging bridge drains them
        sent += asm.update(main, 400.0 - k, 0.1 * k)
        sent += asm.update(aux, 12.0 - k, 0.1 * k)
    sent += asm.flush()
    assert [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"], s.source_time) for s in sent] == [
        (400000.0, 12000.0, 0.0), (399000.0, 11000.0, 0.1), (398000.0, 10000.0, 0.2)]
    # only one tag of a sample changed (the aux load held): the message still goes out, once
    assert asm.update(main, 390.0, 0.3) == []
    assert [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"]) for s in asm.flush()] == [(390000.0, 10000.0)]
    # without source timestamps a tag changing again starts the next sample
    assert asm.update(main, 389.0, None) == []
    assert [s.fields["main_hoist_kg"] for s in asm.update(main, 388.0, None)] == [389000.0]
    assert [s.fields["main_hoist_kg"] for s in asm.flush()] == [388000.0]


def test_samples_queued_in_one_publish_response_pair_by_their_stamps() -> None:
    """A publish response lists each monitored item's queued values together (the asyncua server,
    and any server with a queue size > 1, when two PLC samples fell in one publishing interval):
    main t1, main t2, aux t1, aux t2 are the samples t1 and t2, in order, never main t2 with aux t1."""
    asm = MessageAssembler(load_plc_config(config_path("plc_reference.yaml")).tags)
    main, aux = "ns=2;s=Crane.MainHoist.Load_t", "ns=2;s=Crane.AuxHoist.Load_t"
    sent = asm.update(main, 400.0, 1.0) + asm.update(aux, 12.0, 1.0)
    batch = [(main, 399.0, 1.1), (main, 398.0, 1.2), (main, 397.0, 1.3), (aux, 11.0, 1.1), (aux, 10.0, 1.3)]
    for node, value, stamp in batch:  # the aux load held at 1.2: that sample keeps its last value
        sent += asm.update(node, value, stamp)
    sent += asm.flush()
    assert [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"], s.source_time) for s in sent] == [
        (400000.0, 12000.0, 1.0), (399000.0, 11000.0, 1.1), (398000.0, 11000.0, 1.2), (397000.0, 10000.0, 1.3)]


def test_a_plc_stamping_each_tag_when_it_reads_it_still_gives_one_message_per_sample() -> None:
    """Main at t, aux at t + 2 ms (a PLC that stamps each tag as it reads it): within the PLC
    config's sample_window_ms they are one sample, stamped t, whatever order they come in and
    with two samples queued in one publish response; with no window each tag would be a sample
    of its own, the first pairing the new main load with the old aux."""
    main, aux = "ns=2;s=Crane.MainHoist.Load_t", "ns=2;s=Crane.AuxHoist.Load_t"
    config = load_plc_config(config_path("plc_reference.yaml"))
    assert config.sample_window_ms == 5.0

    def assembled(window: float, updates: list[tuple[str, float, float]]) -> list[tuple[object, object, float]]:
        asm = MessageAssembler(config.tags, window=window)
        sent = [s for node, value, stamp in updates for s in asm.update(node, value, stamp)] + asm.flush()
        return [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"], round(s.source_time or math.nan, 6))
                for s in sent]

    skewed = [(main, 400.0, 1.0), (aux, 12.0, 1.002),  # one at a time
              (main, 399.0, 1.1), (main, 398.0, 1.2), (aux, 11.0, 1.102), (aux, 10.0, 1.202),  # queued
              (aux, 9.0, 1.302), (main, 397.0, 1.3)]  # aux first
    expected = [(400000.0, 12000.0, 1.0), (399000.0, 11000.0, 1.1), (398000.0, 10000.0, 1.2),
                (397000.0, 9000.0, 1.3)]
    assert assembled(0.005, skewed) == expected
    split = assembled(0.0, skewed)
    assert len(split) > len(expected) and (399000.0, 12000.0, 1.1) in split
    # two samples 2 ms apart, queued: a tag joins the nearest sample that lacks its field
    close = [(main, 400.0, 1.0), (main, 399.0, 1.002), (aux, 12.0, 1.0), (aux, 11.0, 1.002)]
    assert assembled(0.005, close) == [(400000.0, 12000.0, 1.0), (399000.0, 11000.0, 1.002)]


def test_bad_plc_configs() -> None:
    tree = _reference_tree()
    tree["tags"] = [t for t in tree["tags"] if t["field"] != "aux_hoist_kg"]
    with pytest.raises(ValueError, match="lacks tags"):
        plc_config_from_dict(tree)
    tree = _reference_tree()
    tree["tags"][0]["field"] = "bogus"
    with pytest.raises(ValueError, match="no field"):
        plc_config_from_dict(tree)
    tree = _reference_tree()
    tree["security"]["policy"] = "Basic128"
    with pytest.raises(ValueError, match="security.policy"):
        plc_config_from_dict(tree)
    for key, value in (("publishing_interval_ms", -1.0), ("sampling_interval_ms", math.nan),
                       ("publishing_interval_ms", 1e9)):
        tree = {**_reference_tree(), key: value}
        with pytest.raises(ValueError, match=f"{key} must be in"):
            plc_config_from_dict(tree)
    assert plc_config_from_dict(_reference_tree()).publishing_interval_ms == 10.0
    for window in (-1.0, math.nan, 1001.0):
        with pytest.raises(ValueError, match="sample_window_ms must be in"):
            plc_config_from_dict({**_reference_tree(), "sample_window_ms": window})
    for size in (0, 1.5, "10", True, 10_001):
        with pytest.raises(ValueError, match="queue_size must be an integer"):
            plc_config_from_dict({**_reference_tree(), "queue_size": size})
    assert plc_config_from_dict(_reference_tree()).queue_size == 100


def test_a_password_never_travels_in_plain_text_unless_configured(tmp_path: Path) -> None:
    tree = _reference_tree()
    tree["security"].update(username="operator", password="secret")
    with pytest.raises(ValueError, match="would travel in plain text"):
        plc_config_from_dict(tree)
    tree["security"]["allow_plaintext_password"] = "yes"  # only a YAML true counts
    with pytest.raises(ValueError, match="would travel in plain text"):
        plc_config_from_dict(tree)
    tree["security"]["allow_plaintext_password"] = True
    assert plc_config_from_dict(tree).allow_plaintext_password
    tree = _reference_tree()
    tree["security"].update(policy="Basic256Sha256", username="operator", password="secret")
    with pytest.raises(ValueError, match="needs security.certificate"):
        plc_config_from_dict(tree)
    tree["security"].update(certificate="bridge_cert.der", private_key="bridge_key.pem", trusted_servers="plcs")
    with pytest.raises(ValueError, match="needs security.certificate"):
        plc_config_from_dict(tree, tmp_path)  # files relative to the config's folder, and there
    write_certificate_pair(tmp_path, "bridge", PLC_BRIDGE_URI, "localhost", server=False)
    (tmp_path / "plcs").mkdir()
    with pytest.raises(ValueError, match="holds no certificate: the bridge would trust no PLC"):
        plc_config_from_dict(tree, tmp_path)
    write_certificate_pair(tmp_path / "plcs", "plc", "urn:plc", "localhost", server=True)
    config = plc_config_from_dict(tree, tmp_path)
    assert config.security_policy == "Basic256Sha256" and config.security_mode == "SignAndEncrypt"
    assert config.certificate == tmp_path / "bridge_cert.der"
    tree["security"]["mode"] = "Encrypt"
    with pytest.raises(ValueError, match="security.mode"):
        plc_config_from_dict(tree, tmp_path)



def _heard(node: Any, typ: type, topic: str, qos: Any) -> list[Any]:
    """(wall time, message) of each message ``node`` hears on ``topic``."""
    heard: list[Any] = []
    node.create_subscription(typ, topic, lambda m: heard.append((time.monotonic(), m)), qos)
    return heard


def test_bridge_shadows_plc_sim_and_survives_a_plc_outage(tmp_path: Path) -> None:
    bag = write_charge(ChargeSpec("plc_charge", 11, 0.3, 331500.0, (0, 5, 60), (0, 0, 25), ladle_id="L31",
                                  heat_id="H26-0007", ladle_id_every_s=0.0), load_plant(), tmp_path)
    record = read_charge(bag)
    port = free_port()
    endpoint = f"opc.tcp://127.0.0.1:{port}/ladle_twin/plc"
    tree = _reference_tree()
    tree.update(endpoint=endpoint, reconnect_min_s=0.2, reconnect_max_s=1.0)
    plc_file = tmp_path / "plc.yaml"
    plc_file.write_text(yaml.safe_dump(tree))
    ns = f"/plc_{uuid.uuid4().hex[:8]}"
    # the PLC stamps the aux load 3 ms after the main one, as a PLC stamping each tag as it reads it
    sim_cmd = [*CLI, "plc-sim", str(bag), "--plc-config", str(plc_file), "--rate", "2", "--tag-skew-ms", "3"]
    sim = subprocess.Popen(sim_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    bridge = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.plc_bridge_node", "--ros-args",
                               "-p", f"plc_config:={plc_file}", "-r", f"__ns:={ns}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("plc_test_listener")
    cells: list[tuple[float, LoadCells]] = _heard(node, LoadCells, f"{ns}/crane/load_cells", 100)
    hoist: list[tuple[float, HoistCommand]] = _heard(node, HoistCommand, f"{ns}/crane/hoist_cmd", 100)
    ladles: list[tuple[float, LadleIdentity]] = _heard(node, LadleIdentity, f"{ns}/crane/ladle_id",
                                                       WRITER_QOS[LADLE_ID_TOPIC])
    diagnostics: list[tuple[float, DiagnosticArray]] = _heard(node, DiagnosticArray, f"{ns}/diagnostics", 10)

    def levels() -> list[tuple[float, int]]:
        return [(t, msg.status[0].level[0]) for t, msg in diagnostics]

    def spin_until(done: Callable[[], object], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not done() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        return bool(done())

    try:
        assert spin_until(lambda: len(cells) > 20 and len(hoist) > 20, 60), "no data from the bridge"
        # values are the bag's, converted back through the tag map (t -> kg, mm/s -> m/s), each
        # message one sample of the bag: its main and aux loads together, never a new main with an old aux
        # (within 1 mg: t -> kg through the tag map is not bit-exact, and rounding would cut at a boundary)
        paired = [bool(np.any((np.abs(record.main_hoist_kg - m.main_hoist_kg) < 1e-6)
                              & (np.abs(record.aux_hoist_kg - m.aux_hoist_kg) < 1e-6))) for _, m in cells]
        assert all(paired), f"{len(paired) - sum(paired)} of {len(paired)} messages not a sample of the bag"
        assert all(abs(m.aux_trolley_speed) < 1.0 for _, m in hoist)
        # the ladle tracking's text tags: the ladle on the hooks, stamped when the PLC wrote it
        assert spin_until(lambda: ladles, 10), "no crane/ladle_id from the bridge"
        assert [(m.ladle_id, m.heat_id) for _, m in ladles] == [("L31", "H26-0007")]
        first_cells = min(stamp_seconds(m.header.stamp) for _, m in cells)
        assert stamp_seconds(ladles[0][1].header.stamp) <= first_cells + 0.2
        # the PLC goes away for a while
        sim.terminate()
        sim.wait(timeout=10)
        stopped = time.monotonic()
        assert spin_until(lambda: any(t > stopped and lvl == 3 for t, lvl in levels()), 20), "no STALE"
        spin_until(lambda: False, 3.0)
        gap_end = time.monotonic()
        # nothing is invented while it is away (allow what was in flight at the stop)
        assert not [m for t, m in cells if stopped + 1.0 < t < gap_end]
        sim = subprocess.Popen(sim_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        assert spin_until(lambda: any(t > gap_end for t, _ in cells), 30), "no data after the PLC came back"
        # hoist commands too, though their trolley tags never change (sent once, on subscribing)
        assert spin_until(lambda: any(t > gap_end for t, _ in hoist), 10), "no hoist_cmd after the PLC came back"
        assert spin_until(lambda: any(t > gap_end for t, _ in ladles), 10), "no ladle_id after the PLC came back"
        assert spin_until(lambda: levels()[-1][0] > gap_end and levels()[-1][1] == 0, 10), levels()[-3:]
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for proc in (sim, bridge):
            proc.terminate()
            proc.wait(timeout=10)


def test_a_sample_split_over_two_publish_responses_is_one_message() -> None:
    """A PLC sample's tags may come in two publish responses, or more: a sample not complete at
    the end of its response waits, however long that takes on the clock, rather than send the
    new main load with the old aux load; a complete one goes out at once; one whose other tag did
    not change goes out at the end of the response that brought its message's next sample, or,
    when none comes (a quiet PLC), once the caller flushes it after ``held`` s."""
    now = [0.0]
    asm = MessageAssembler(load_plc_config(config_path("plc_reference.yaml")).tags, clock=lambda: now[0])
    main, aux = "ns=2;s=Crane.MainHoist.Load_t", "ns=2;s=Crane.AuxHoist.Load_t"
    assert asm.update(main, 400.0, 1.0) == [] and asm.update(aux, 12.0, 1.0) != []  # complete: at once
    assert asm.end_batch() == []
    assert asm.update(main, 399.0, 1.1) == []
    assert asm.end_batch() == []  # the aux tag of that sample may come in the next response
    assert asm.end_batch() == []  # or later (a PLC that writes its tags apart, and is late)
    now[0] = 5.0  # a loaded machine: the next response seconds later
    sent = asm.update(aux, 11.0, 1.1)
    assert [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"], s.source_time) for s in sent] == [
        (399000.0, 11000.0, 1.1)]
    assert asm.update(main, 398.0, 1.2) == []  # the aux load unchanged this time
    assert asm.end_batch() == []
    assert asm.update(main, 397.0, 1.3) == []
    assert [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"], s.source_time) for s in asm.end_batch()] == [
        (398000.0, 11000.0, 1.2)]  # its next sample began: the aux load did not change
    now[0] = 5.01
    assert asm.flush(held=0.1) == []  # 1.3 s: the PLC may still send its aux load
    now[0] = 5.2
    assert [(s.fields["main_hoist_kg"], s.fields["aux_hoist_kg"]) for s in asm.flush(held=0.1)] == [
        (397000.0, 11000.0)]


def test_backoff_an_outage_doubles_the_wait_to_the_most_and_a_session_starts_it_over() -> None:
    backoff = Backoff(0.25, 1.0, 10.0)
    assert [backoff.failed(False) for _ in range(5)] == [0.25, 0.5, 1.0, 1.0, 1.0]
    backoff.connected()
    assert backoff.failed(False) == 0.25


def test_backoff_a_refused_certificate_or_password_waits_longer() -> None:
    backoff = Backoff(0.5, 1.0, 10.0)
    assert backoff.failed(True) == 10.0
    assert backoff.failed(False) == 0.5  # the PLC away instead: quick again
    backoff.connected()
    assert backoff.failed(False) == 0.5


def test_the_default_back_off_finds_a_returning_plc_within_two_seconds() -> None:
    """The bridge cannot know when the PLC returns: whatever the outage, its next attempt comes
    within ``reconnect_max_s`` (1 s by default) of the return."""
    config = load_plc_config(config_path("plc_reference.yaml"))
    backoff = Backoff(config.reconnect_min_s, config.reconnect_max_s, config.reconnect_refused_s)
    assert max(backoff.failed(False) for _ in range(100)) <= 1.0
    for bad, message in ((0.0, "reconnect_min_s must be in"), (math.nan, "reconnect_min_s must be in"),
                         (5.0, "reconnect_max_s .* is below reconnect_min_s")):
        tree = yaml.safe_load(config_path("plc_reference.yaml").read_text())
        tree["reconnect_min_s"] = bad
        with pytest.raises(InputError, match=message):
            plc_config_from_dict(tree, config_path("plc_reference.yaml").parent)
