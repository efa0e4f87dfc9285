"""PLC-side security over real OPC UA on loopback: plc-sim serving Basic256Sha256 (Sign and
SignAndEncrypt, trusted clients, a user with a password) and the bridge's session
(:func:`connect_plc`) against it: connects when configured right, refuses in one line on an
untrusted server, wrong credentials or a certificate the PLC does not trust, and never sends a
password in plain text unless told to."""

from __future__ import annotations

import asyncio
import shutil
import subprocess
import sys
import time
import uuid
from collections.abc import Awaitable, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from asyncua import ua
from diagnostic_msgs.msg import DiagnosticArray
from helpers.ports import free_port
from ladle_twin_msgs.msg import LoadCells

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.charge import read_charge
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.opcua.certs import PLC_BRIDGE_URI, write_certificate_pair
from ladle_twin_ros.opcua.plc_client import PlcConnectError, connect_plc
from ladle_twin_ros.opcua.plc_sim import run_plc_sim, tag_events
from ladle_twin_ros.opcua.plc_tags import PlcConfig, load_plc_config
from ladle_twin_ros.opcua.security import load_server_security

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
LOAD_TAG = "ns=2;s=Crane.MainHoist.Load_t"



@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`ladle-twin plc-certs` output: plc.yaml (bridge), plc_sim.yaml (server security)."""
    folder = tmp_path_factory.mktemp("plc_trial")
    out = subprocess.run([*CLI, "plc-certs", str(folder)], capture_output=True, text=True, timeout=60,
                         check=False)
    assert out.returncode == 0, out.stderr
    return folder


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_charge(ChargeSpec("secure_charge", 3, 0.3, 331000.0, (0, 5, 40), (0, 0, 20)), load_plant(),
                        tmp_path_factory.mktemp("bag"))


def _serve(trial: Path, bag: Path, check: Callable[[PlcConfig], Awaitable[object]], **sim: Any) -> None:
    """Run a secure plc-sim (its security changed by ``sim``) and ``check(bridge config)``."""
    bridge = replace(load_plc_config(trial / "plc.yaml"), endpoint=f"opc.tcp://127.0.0.1:{free_port()}/plc")
    security = replace(load_server_security(trial / "plc_sim.yaml", "plc-sim security"), **sim)
    events = tag_events(read_charge(bag), bridge)

    async def main() -> None:
        started = asyncio.Event()
        server = asyncio.create_task(run_plc_sim(events, bridge, bridge.endpoint, rate=1.0, started=started,
                                                 security=security))
        up = asyncio.create_task(started.wait())
        await asyncio.wait((up, server), timeout=30, return_when=asyncio.FIRST_COMPLETED)
        if server.done():
            server.result()  # raises what stopped it
        assert up.done(), "the secure plc-sim did not start"
        try:
            await check(bridge)
        finally:
            server.cancel()
            with pytest.raises(asyncio.CancelledError):
                await server
    asyncio.run(main())


async def _read_load(config: PlcConfig) -> float:
    client = await connect_plc(config, timeout=5.0)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # the bag's first sample is written a moment after start
            value = await client.get_node(LOAD_TAG).read_data_value(raise_on_bad_status=False)
            if value.StatusCode is not None and value.StatusCode.is_good() and value.Value is not None:
                return float(value.Value.Value)
            await asyncio.sleep(0.1)
        raise AssertionError("no load cell value from the secure plc-sim")
    finally:
        await client.disconnect()


def test_bridge_connects_with_sign_and_with_sign_and_encrypt(trial: Path, bag: Path) -> None:
    async def check(config: PlcConfig) -> None:
        for mode in ("SignAndEncrypt", "Sign"):
            assert 300.0 < await _read_load(replace(config, security_mode=mode)) < 800.0  # tonnes
        # an open client finds no endpoint on a secured PLC
        with pytest.raises(PlcConnectError, match="No matching endpoints|BadSecurityPolicyRejected"):
            await connect_plc(replace(config, security_policy="None", username="", password=""))
    _serve(trial, bag, check)


def test_refusals_are_one_clear_line(trial: Path, bag: Path, tmp_path: Path) -> None:
    other = tmp_path / "trusts_another_plc"
    write_certificate_pair(other, "other_plc", "urn:other:plc", "localhost", server=True)
    (other / "other_plc_key.pem").unlink()
    rogue_cert, rogue_key = write_certificate_pair(tmp_path, "rogue", PLC_BRIDGE_URI, "localhost", server=False)

    async def refused(config: PlcConfig, pattern: str) -> str:
        with pytest.raises(PlcConnectError, match=pattern) as info:
            await connect_plc(config, timeout=5.0)
        message = str(info.value)
        assert info.value.permanent and "\n" not in message
        return message

    async def check(config: PlcConfig) -> None:
        # the PLC's certificate is not in trusted_servers: nothing (no password) is sent
        message = await refused(replace(config, trusted_servers=other), "server certificate is not trusted")
        assert "BadCertificateUntrusted" in message and str(other) in message and "SHA-1" in message
        (other / "other_plc_cert.der").unlink()  # emptied while the bridge runs
        await refused(replace(config, trusted_servers=other), "holds no certificate")
        await refused(replace(config, password="wrong"), "refused user 'operator'.*BadUserAccessDenied")
        await refused(replace(config, username="intruder"), "refused user 'intruder'")
        await refused(replace(config, certificate=rogue_cert, private_key=rogue_key),
                      "refused the bridge's certificate")
    _serve(trial, bag, check)
    # a PLC that only offers Sign
    _serve(trial, bag, lambda config: refused(config, "offers no Basic256Sha256 SignAndEncrypt endpoint"),
           policies=("Basic256Sha256_Sign",))


def test_no_plain_text_password_unless_configured(trial: Path, bag: Path) -> None:
    """A PLC whose Sign endpoint takes the user token unencrypted (policy None): the bridge does
    not send the password, unless allow_plaintext_password is true."""
    async def check(config: PlcConfig) -> None:
        sign = replace(config, security_mode="Sign")
        original = connect_plc.__globals__["_PlcClient"].server_policy

        def unencrypted_token(self: Any, token_type: ua.UserTokenType) -> ua.UserTokenPolicy:
            policy: ua.UserTokenPolicy = original(self, token_type)
            policy.SecurityPolicyUri = "http://opcfoundation.org/UA/SecurityPolicy#None"
            return policy
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(connect_plc.__globals__["_PlcClient"], "server_policy", unencrypted_token)
            with pytest.raises(PlcConnectError, match="in plain text.*not sent") as info:
                await connect_plc(sign, timeout=5.0)
            assert info.value.permanent
            # over SignAndEncrypt the channel itself is encrypted: allowed
            assert 300.0 < await _read_load(config) < 800.0
            assert 300.0 < await _read_load(replace(sign, allow_plaintext_password=True)) < 800.0
    _serve(trial, bag, check)


def test_bridge_node_over_a_secure_plc_and_its_error_on_a_wrong_password(trial: Path, bag: Path,
                                                                         tmp_path: Path) -> None:
    """plc-sim --security and two plc_bridge_node processes: one configured right publishes the
    load cells over SignAndEncrypt; one with a wrong password says ERROR with the reason."""
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/plc"
    tree = yaml.safe_load((trial / "plc.yaml").read_text())
    tree["endpoint"] = endpoint
    configs = {}
    for name, password in (("good", tree["security"]["password"]), ("bad", "wrong")):
        folder = tmp_path / name
        shutil.copytree(trial, folder)
        tree["security"]["password"] = password
        (folder / "plc.yaml").write_text(yaml.safe_dump(tree))
        configs[name] = folder / "plc.yaml"
    sim = subprocess.Popen([*CLI, "plc-sim", str(bag), "--plc-config", str(configs["good"]), "--security",
                            str(trial / "plc_sim.yaml"), "--rate", "2"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ns = {name: f"/sec_{name}_{uuid.uuid4().hex[:6]}" for name in configs}
    bridges = [subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.plc_bridge_node", "--ros-args",
                                 "-p", f"plc_config:={configs[name]}", "-r", f"__ns:={ns[name]}"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
               for name in configs]
    rclpy.init()
    node = rclpy.create_node("plc_security_listener")
    cells: list[LoadCells] = []
    bad_status: list[tuple[int, str]] = []
    node.create_subscription(LoadCells, f"{ns['good']}/crane/load_cells", cells.append, 100)

    def on_bad(msg: DiagnosticArray) -> None:
        bad_status.append((msg.status[0].level[0], msg.status[0].message))

    node.create_subscription(DiagnosticArray, f"{ns['bad']}/diagnostics", on_bad, 10)
    try:
        deadline = time.monotonic() + 60
        while (len(cells) < 10 or not any(lvl == 2 for lvl, _ in bad_status)) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert len(cells) >= 10, "no load cells from the bridge over SignAndEncrypt"
        assert all(300000.0 < c.main_hoist_kg < 800000.0 for c in cells)
        errors = [msg for lvl, msg in bad_status if lvl == 2]
        assert errors, f"the bridge with a wrong password never said ERROR: {bad_status[-3:]}"
        assert "refused user 'operator'" in errors[-1] and "BadUserAccessDenied" in errors[-1]
        assert not cells or all(lvl != 0 for lvl, _ in bad_status)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for proc in (*bridges, sim):
            proc.terminate()
        logs = [proc.communicate(timeout=20)[1] for proc in bridges]
    # the refusal is logged once, as one line, not once per retry; no traceback
    assert logs[1].count("PLC connection refused") == 1, logs[1]
    assert "Traceback" not in logs[0] + logs[1], logs
