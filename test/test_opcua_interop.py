"""The HMI server with a client of another OPC UA stack: node-opcua (JavaScript), as SCADA and
HMI products bring their own stacks. Basic256Sha256 SignAndEncrypt with an X509 user identity,
browse, values with units and ranges, the refused write, a subscription; an untrusted
certificate refused. node-opcua is installed by ``make test`` into .venv/opcua_js."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from helpers.ports import free_port

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.opcua.certs import (
    CLIENT_URI,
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

ROOT = Path(__file__).resolve().parents[1]
CLIENT_JS = ROOT / "test" / "opcua_js" / "hmi_client.js"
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
                      stamp0: float) -> tuple[int, dict[str, Any] | None, str]:
    """node-opcua's run against ``endpoint``: once it says it subscribed, the TILTS are written
    0.05 s apart (stamped ``stamp0`` + k); its exit code, its JSON result and its stderr."""
    proc = await asyncio.create_subprocess_exec(
        NODE or "node", str(CLIENT_JS), endpoint, CLIENT_URI, str(_pem(cert)), str(key), str(pki), "Crane1",
        "TiltAngle", str(TILTS[-1]), "30", stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
        env={**os.environ, "NODE_PATH": str(NODE_MODULES)})
    assert proc.stdout is not None and proc.stderr is not None
    result = None
    async with asyncio.timeout(60):
        while line := (await proc.stdout.readline()).decode():
            if line.strip() == "subscribed":
                for k, tilt in enumerate(TILTS):
                    await server.write({"TiltAngle": tilt}, stamp=stamp0 + k)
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


def _serve(config: HmiConfig, cert: Path, key: Path, pki: Path) -> tuple[int, dict[str, Any] | None, str]:
    """The HMI server of ``config`` with a few values written, and node-opcua's run against it."""
    async def main() -> tuple[int, dict[str, Any] | None, str]:
        server = HmiServer(config, hmi_variables(load_plant(), config.limits))
        await server.start()
        try:
            await server.write({"PouredMass": 123456.0, "TiltAngle": 1.5}, stamp=1000.25)
            return await _run_client(config.endpoint, cert, key, pki, server, 2000.0)
        finally:
            await server.stop()
    return asyncio.run(main())


def test_a_node_opcua_client_browses_reads_and_subscribes(tmp_path: Path) -> None:
    certs = make_trial_certificates(tmp_path / "certs")
    config = _config(certs)
    code, out, stderr = _serve(config, certs.client_certificate, certs.client_private_key, tmp_path / "pki")
    assert code == 0 and out is not None, stderr[-3000:]
    variables = hmi_variables(load_plant(), config.limits)
    assert out["children"] == sorted({v.path.split("/")[0] for v in variables})
    assert out["poured"] == {"value": 123456.0, "status": "Good", "type": "Double", "source_time": 1000.25}
    poured = next(v for v in variables if v.path == "PouredMass")
    assert out["EURange"] == {"low": poured.low, "high": poured.high}
    units = out["EngineeringUnits"]
    assert units["unitId"] == unit_information("kg").UnitId and units["displayName"]["text"] == "kg"
    assert out["write_status"] == "BadUserAccessDenied"  # HMI clients read; they do not write the twin
    changes = out["changes"]
    # every value written after the client subscribed, in order, with the twin's stamps
    assert [c for c in changes if c[0] >= 2000.0] == [[2000.0 + k, t] for k, t in enumerate(TILTS)], changes


def test_a_node_opcua_client_with_an_untrusted_certificate_is_refused(tmp_path: Path) -> None:
    certs = make_trial_certificates(tmp_path / "certs")
    rogue_cert, rogue_key = write_certificate_pair(tmp_path, "rogue", CLIENT_URI, "localhost", server=False)
    code, out, stderr = _serve(_config(certs), rogue_cert, rogue_key, tmp_path / "pki")
    assert code != 0 and out is None, out
    assert "BadCertificateUntrusted" in stderr, stderr[-3000:]
