"""The twin's OPC UA ends with peers of another stack, node-opcua (JavaScript), as PLCs, SCADA
and HMI products bring their own: the HMI server with a node-opcua client (Basic256Sha256
SignAndEncrypt with an X509 user identity, browse, values with units and ranges, the refused
write, a subscription; an untrusted certificate refused), and plc_bridge_node with a node-opcua
crane PLC that stamps each tag as it reads it. node-opcua is installed by ``make test`` into
.venv/opcua_js."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from helpers.ports import free_port
from ladle_twin_msgs.msg import LoadCells

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.opcua.certs import (
    CLIENT_URI,
    PLC_BRIDGE_URI,
    PLC_SIM_URI,
    TrialCertificates,
    make_trial_certificates,
    write_certificate_pair,
)
from ladle_twin_ros.opcua.hmi_server import (
    HmiConfig,
    HmiServer,
    hmi_config_from_dict,
    hmi_variables,
    unit_information,
)
from ladle_twin_ros.opcua.plc_sim import tag_events
from ladle_twin_ros.opcua.plc_tags import plc_config_from_dict
from ladle_twin_ros.resources import config_path

ROOT = Path(__file__).resolve().parents[1]
CLIENT_JS = ROOT / "test" / "opcua_js" / "hmi_client.js"
PLC_JS = ROOT / "test" / "opcua_js" / "plc_server.js"
NODE_MODULES = ROOT / ".venv" / "opcua_js" / "node_modules"
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(NODE is None or not NODE_MODULES.is_dir(),
                                reason="node or node-opcua missing (make test installs it with npm)")
TILTS = [20.0 + 0.5 * k for k in range(10)]  # deg, written once the client subscribed


def _pem(der_certificate: Path) -> Path:
    """node-opcua reads a PEM certificate; the trial set writes DER."""
    pem = der_certificate.with_suffix(".pem")
    pem.write_bytes(x509.load_der_x509_certificate(der_certificate.read_bytes()).public_bytes(Encoding.PEM))
    return pem


async def _run_client(endpoint: str, cert: Path, key: Path, pki: Path, server: HmiServer,
                      deadbands: list[tuple[int, float]]) -> tuple[int, dict[str, Any] | None, str]:
    """node-opcua's run against ``endpoint`` (TiltAngle watched unfiltered and with each of
    ``deadbands``): once it says it subscribed, the TILTS are written 0.05 s apart (stamped
    2000 + k s); its exit code, its JSON result and its stderr."""
    proc = await asyncio.create_subprocess_exec(
        NODE or "node", str(CLIENT_JS), endpoint, CLIENT_URI, str(_pem(cert)), str(key), str(pki), "Crane1",
        "TiltAngle", str(TILTS[-1]), "30", *(f"{kind}:{value!r}" for kind, value in deadbands),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
        env={**os.environ, "NODE_PATH": str(NODE_MODULES)})
    assert proc.stdout is not None and proc.stderr is not None
    result = None
    async with asyncio.timeout(60):
        while line := (await proc.stdout.readline()).decode():
            if line.strip() == "subscribed":
                for k, tilt in enumerate(TILTS):
                    await server.write({"TiltAngle": tilt}, stamp=2000.0 + k)
                    await asyncio.sleep(0.05)
            elif line.startswith("{"):
                result = json.loads(line)
        stderr = (await proc.stderr.read()).decode()
        code = await proc.wait()
    return code, result, stderr


def _config(certs: TrialCertificates) -> HmiConfig:
    return hmi_config_from_dict({
        "endpoint": f"opc.tcp://127.0.0.1:{free_port()}/hmi", "crane": "Crane1",
        "alarms": {"max_pour_rate": 5000.0, "max_weight_error_percent": 5.0},
        "security": {"certificate": str(certs.server_certificate), "private_key": str(certs.server_private_key),
                     "trusted_clients": str(certs.trusted_clients)}})


def _serve(config: HmiConfig, cert: Path, key: Path, pki: Path,
           deadbands: list[tuple[int, float]] | None = None) -> tuple[int, dict[str, Any] | None, str]:
    """The HMI server of ``config`` with a few values written, and node-opcua's run against it."""
    async def main() -> tuple[int, dict[str, Any] | None, str]:
        server = HmiServer(config, hmi_variables(load_plant(), config.limits))
        await server.start()
        try:
            await server.write({"PouredMass": 123456.0, "TiltAngle": 1.5}, stamp=1000.25)
            return await _run_client(config.endpoint, cert, key, pki, server, deadbands or [])
        finally:
            await server.stop()
    return asyncio.run(main())


def test_a_node_opcua_client_browses_reads_and_subscribes_with_the_standards_deadbands(tmp_path: Path) -> None:
    """Browse, a value with its units and range, the refused write, and TiltAngle watched three
    ways. SCADA subscribes to analog values with deadbands. OPC UA Part 4 7.22.2: a value goes
    out when it differs from the last one *reported* by more than the deadband, so a tilt moving
    0.5 deg per sample under a 0.6 deg deadband is reported every other sample (asyncua's own
    rule compared it with the previous sample: never); Part 8 7.2: a percent deadband is that
    share of the EURange (asyncua reported every change)."""
    certs = make_trial_certificates(tmp_path / "certs")
    config = _config(certs)
    variables = hmi_variables(load_plant(), config.limits)
    tilt = next(v for v in variables if v.path == "TiltAngle")
    band = 1.2 / (tilt.high - tilt.low) * 100.0  # % of the EURange: 1.2 deg
    code, out, stderr = _serve(config, certs.client_certificate, certs.client_private_key, tmp_path / "pki",
                               [(1, 0.6), (2, band)])
    assert code == 0 and out is not None, stderr[-3000:]
    assert out["children"] == sorted({v.path.split("/")[0] for v in variables})
    assert out["poured"] == {"value": 123456.0, "status": "Good", "type": "Double", "source_time": 1000.25}
    poured = next(v for v in variables if v.path == "PouredMass")
    assert out["EURange"] == {"low": poured.low, "high": poured.high}
    units = out["EngineeringUnits"]
    assert units["unitId"] == unit_information("kg").UnitId and units["displayName"]["text"] == "kg"
    assert out["write_status"] == "BadUserAccessDenied"  # HMI clients read; they do not write the twin
    unfiltered, absolute, percent = ([c for c in item if c[0] >= 2000.0] for item in out["changes"])
    # every value written after the client subscribed, in order, with the twin's stamps
    assert unfiltered == [[2000.0 + k, t] for k, t in enumerate(TILTS)], out["changes"]
    assert [v for _, v in absolute] == [20.0, 21.0, 22.0, 23.0, 24.0], out["changes"]
    assert [v for _, v in percent] == [20.0, 21.5, 23.0, 24.5], out["changes"]


def test_a_node_opcua_client_with_an_untrusted_certificate_is_refused(tmp_path: Path) -> None:
    certs = make_trial_certificates(tmp_path / "certs")
    rogue_cert, rogue_key = write_certificate_pair(tmp_path, "rogue", CLIENT_URI, "localhost", server=False)
    code, out, stderr = _serve(_config(certs), rogue_cert, rogue_key, tmp_path / "pki")
    assert code != 0 and out is None, out
    assert "BadCertificateUntrusted" in stderr, stderr[-3000:]


def test_the_bridge_reads_every_sample_of_a_node_opcua_plc(tmp_path: Path) -> None:
    """A node-opcua PLC (Basic256Sha256 SignAndEncrypt with a user and password, its tags in
    ns=1, publishing every 50 ms at the least; each aux load stamped 4 ms after its main load and
    written 30 ms after it, so the two often come in two publish responses) plays 8 s of a
    charge at rate 2: every load-cell message the bridge sends is one of the bag's samples at its
    own stamp (to the PLC's 1 ms), none lost from the first on, never the new main load with the
    old aux load."""
    record = read_charge(write_charge(ChargeSpec("interop", 31, 0.3, 331500.0, (0, 5, 60), (0, 0, 25)),
                                      load_plant(), tmp_path))
    certs = make_trial_certificates(tmp_path / "certs", "localhost", ("plc", PLC_SIM_URI),
                                    ("plc_bridge", PLC_BRIDGE_URI))
    trusted = tmp_path / "plc_pki" / "trusted" / "certs"  # node-opcua's store of the clients it trusts
    trusted.mkdir(parents=True)
    shutil.copy(certs.client_certificate, trusted)
    tree = yaml.safe_load(config_path("plc_reference.yaml").read_text())
    port = free_port()
    tree["endpoint"] = f"opc.tcp://127.0.0.1:{port}/plc"
    tree["security"].update(policy="Basic256Sha256", mode="SignAndEncrypt", username="operator",
                            password="not-the-default", certificate=str(certs.client_certificate),
                            private_key=str(certs.client_private_key), trusted_servers=str(certs.trusted_servers))
    for tag in tree["tags"]:  # node-opcua's own namespace is ns=1
        tag["node_id"] = tag["node_id"].replace("ns=2;", "ns=1;")
    (tmp_path / "plc.yaml").write_text(yaml.safe_dump(tree))
    config = plc_config_from_dict(tree)
    aux = next(t["node_id"] for t in tree["tags"] if t["field"] == "aux_hoist_kg")
    events = [(t, node.partition(";s=")[2], raw, 0.03 if node == aux else 0.0)
              for t, node, raw in tag_events(record, config, tag_skew=0.004) if t < 8.0]
    (tmp_path / "events.json").write_text(json.dumps(events))
    start = min(float(record.cells_time[0]), float(record.angle_time[0]), float(record.hoist_time[0]))
    epoch = round(time.time() + 4.0, 3)  # the bridge connects meanwhile; the samples before it did are not asked for
    plc = subprocess.Popen([NODE or "node", str(PLC_JS), str(port), str(tmp_path / "events.json"), f"{epoch:.3f}",
                            "2", str(tmp_path / "plc_pki"), "2", str(_pem(certs.server_certificate)),
                            str(certs.server_private_key), PLC_SIM_URI, "operator", "not-the-default"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, env={**os.environ, "NODE_PATH": str(NODE_MODULES)})
    ns = f"/interop_{uuid.uuid4().hex[:8]}"
    bridge = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.plc_bridge_node", "--ros-args",
                               "-p", f"plc_config:={tmp_path / 'plc.yaml'}", "-r", f"__ns:={ns}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    node = rclpy.create_node("interop_listener")
    cells: list[LoadCells] = []
    node.create_subscription(LoadCells, f"{ns}/crane/load_cells", cells.append, 500)
    last = epoch + max(t for t, *_ in events)
    try:
        deadline = time.monotonic() + 60
        while not (cells and stamp_seconds(cells[-1].header.stamp) >= last - 0.2) and time.monotonic() < deadline \
                and plc.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for proc in (bridge, plc):
            proc.terminate()
        _, bridge_err = bridge.communicate(timeout=10)
        _, plc_err = plc.communicate(timeout=10)
    assert cells, f"no load cells from the bridge: {plc_err[-2000:]} {bridge_err[-2000:]}"
    bag_t = np.array([stamp_seconds(m.header.stamp) - epoch + start for m in cells])
    k = np.searchsorted(record.cells_time, bag_t - 0.0015)
    off = [(round(float(t), 4), m.main_hoist_kg, m.aux_hoist_kg)
           for t, m, j in zip(bag_t, cells, k, strict=True) if abs(record.cells_time[j] - t) >= 0.0015]
    assert not off, f"messages stamped off the bag's samples (bag time, main, aux): {off}"
    assert [m.main_hoist_kg for m in cells] == pytest.approx(record.main_hoist_kg[k].tolist(), rel=1e-9)
    assert [m.aux_hoist_kg for m in cells] == pytest.approx(record.aux_hoist_kg[k].tolist(), rel=1e-9)
    assert k.tolist() == list(range(k[0], k[-1] + 1)), "samples lost or repeated"
    print(f"{len(cells)} load-cell samples from the node-opcua PLC, the first {bag_t[0] - start:.1f} s into the bag")
