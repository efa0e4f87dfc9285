"""The whole live chain with real servers on loopback: plc-sim (OPC UA server playing a charge
as PLC tags) -> plc_bridge_node -> the twin graph (DDS) -> hmi_server_node (OPC UA server,
Basic256Sha256) -> an asyncua client. The PLC is stopped for 10 s mid-pour and restarted."""

from __future__ import annotations

import asyncio
import math
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from asyncua import Client

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.certs import CLIENT_URI, make_trial_certificates
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.pipeline import replay_angle
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.synthetic import ChargeSpec, write_charge

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
C = 0.30
START_DELAY = 12.0  # s from now until the PLC's bag starts (the graph comes up meanwhile)
OUTAGE = (40.0, 50.0)  # bag time the PLC is away
STALE, WARN, OK = 3, 1, 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Recorder:
    """asyncua subscription handler: (SourceTimestamp, value, arrival) per variable."""

    def __init__(self) -> None:
        self.samples: dict[str, list[tuple[float, Any, float]]] = {}

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        stamp = data.monitored_item.Value.SourceTimestamp
        name = node.nodeid.Identifier.rpartition("Crane1.")[2]
        self.samples.setdefault(name, []).append((stamp.timestamp(), val, time.time()))


def test_plc_to_hmi_shadows_the_offline_replay_through_a_plc_outage(tmp_path: Path) -> None:
    plant = load_plant()
    # a fast 80 s charge: the whole pour, with the outage in its middle
    bag = write_charge(ChargeSpec("e2e_charge", 21, C, 331500.0, (0, 5, 20, 80), (0, 0, 30, 88)), plant,
                       tmp_path)
    certs = make_trial_certificates(tmp_path / "certs")
    hmi_endpoint = f"opc.tcp://127.0.0.1:{_free_port()}/ladle_twin/hmi"
    hmi_tree = yaml.safe_load(config_path("hmi_reference.yaml").read_text())
    hmi_tree.update(endpoint=hmi_endpoint, crane="Crane1")
    hmi_tree["security"].update(certificate=str(certs.server_certificate),
                                private_key=str(certs.server_private_key),
                                trusted_clients=str(certs.trusted_clients))
    hmi_tree["alarms"]["max_pour_rate"] = 50000.0
    (tmp_path / "hmi.yaml").write_text(yaml.safe_dump(hmi_tree))
    plc_tree = yaml.safe_load(config_path("plc_reference.yaml").read_text())
    plc_tree.update(endpoint=f"opc.tcp://127.0.0.1:{_free_port()}/ladle_twin/plc", reconnect_min_s=0.2,
                    reconnect_max_s=1.0)
    (tmp_path / "plc.yaml").write_text(yaml.safe_dump(plc_tree))
    ns = f"/e2e_{uuid.uuid4().hex[:8]}"
    epoch = time.time() + START_DELAY
    sim_cmd = [*CLI, "plc-sim", str(bag), "--plc-config", str(tmp_path / "plc.yaml"), "--epoch", f"{epoch:.6f}"]
    graph = subprocess.Popen([*CLI, "run", "--plc-config", str(tmp_path / "plc.yaml"), "--hmi-config",
                              str(tmp_path / "hmi.yaml"), "--c", str(C), "--namespace", ns, "--log-dir",
                              str(tmp_path / "logs")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sim = subprocess.Popen(sim_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    recorder = _Recorder()
    bridge_levels: list[tuple[float, int]] = []  # (bag time seen, level)

    def level_now() -> int | None:
        got = recorder.samples.get("Health.plc_bridge_nodeLevel")
        return got[-1][1] if got else None

    async def until(done: Any, deadline: float, what: str) -> None:
        while not done():
            assert time.time() < deadline, f"timed out waiting for {what}"
            await asyncio.sleep(0.1)

    async def watch() -> None:
        nonlocal sim
        end = epoch + 60.0  # the HMI server is up well before the charge starts
        while True:
            client = Client(hmi_endpoint, timeout=5.0)
            client.application_uri = CLIENT_URI
            try:  # the secure setup itself asks the server for its endpoints
                await client.set_security_string(
                    f"Basic256Sha256,SignAndEncrypt,{certs.client_certificate},{certs.client_private_key}")
                await client.load_client_certificate(str(certs.client_certificate))
                await client.load_private_key(str(certs.client_private_key))
                await client.connect()
                break
            except (OSError, TimeoutError):
                assert time.time() < end, "the HMI server did not come up"
                await asyncio.sleep(0.5)
        try:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            sub = await client.create_subscription(50, recorder)
            names = ("PouredMass", "MeasuredHmMass", "Health.plc_bridge_nodeLevel")
            await sub.subscribe_data_change([client.get_node(f"ns={idx};s=Crane1.{n}") for n in names])
            await until(lambda: time.time() > epoch + OUTAGE[0], epoch + OUTAGE[0] + 5, "mid-pour")
            sim.send_signal(signal.SIGTERM)
            sim.wait(timeout=10)
            await until(lambda: level_now() == STALE, epoch + OUTAGE[1], "the bridge to report STALE")
            bridge_levels.append((time.time() - epoch, STALE))
            await until(lambda: time.time() > epoch + OUTAGE[1], epoch + OUTAGE[1] + 5, "the outage's end")
            sim = subprocess.Popen(sim_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            await until(lambda: level_now() in (OK, WARN), epoch + OUTAGE[1] + 20, "the bridge to reconnect")
            bridge_levels.append((time.time() - epoch, level_now()))
            # the pour ends at 80 s; angle-mode output trails the last tilt sample by one period
            # the pour ends at 80 s (angle-mode output trails the last tilt sample by one period);
            # an unchanged value sends no notification, so read the stamp of the newest one
            poured_node = client.get_node(f"ns={idx};s=Crane1.PouredMass")
            while True:
                newest = await poured_node.read_data_value()
                if newest.SourceTimestamp is not None and newest.SourceTimestamp.timestamp() - epoch >= 79.0:
                    break
                assert time.time() < epoch + 110, f"the HMI never showed the pour's end ({newest})"
                await asyncio.sleep(0.2)
        finally:
            await client.disconnect()

    try:
        asyncio.run(watch())
    finally:
        for proc in (sim, graph):
            proc.send_signal(signal.SIGTERM)
        for proc in (sim, graph):
            proc.wait(timeout=30)

    offline = replay_angle(read_charge(bag), plant, C)
    m0 = offline.initial_hm_mass
    known = [s for s in recorder.samples["PouredMass"] if math.isfinite(s[1])]  # NaN: not yet known
    t = np.array([s[0] - epoch for s in known])
    poured = np.array([s[1] for s in known])
    expected = np.interp(t, offline.curve.time, offline.curve.poured_mass)
    worst = np.max(np.abs(poured - expected))
    print(f"HMI poured mass vs offline: worst {worst / 1e3:.2f} t = {100 * worst / m0:.2f} % of the charge "
          f"over {t.size} samples")
    assert worst <= 0.01 * m0, f"HMI poured mass off the offline replay by {worst / 1e3:.2f} t"
    assert poured.max() > 0.95 * m0 and len(t) > 100  # the whole charge was seen, live
    assert any(t < OUTAGE[0]) and any(t > OUTAGE[1] + 5)  # before and after the outage
    # nothing invented while the PLC was away: no load-cell-based value stamped inside the gap
    cells_t = np.array([s[0] - epoch for s in recorder.samples["MeasuredHmMass"] if math.isfinite(s[1])])
    assert not np.any((cells_t > OUTAGE[0] + 0.5) & (cells_t < OUTAGE[1] - 0.5))
    assert np.any(cells_t > OUTAGE[1] + 5)
    assert [lvl for _, lvl in bridge_levels] == [STALE, OK], bridge_levels
