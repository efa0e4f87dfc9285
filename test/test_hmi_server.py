"""The HMI OPC UA server (asyncua, real server and clients on loopback): address space with
engineering units and ranges, and its security: trusted certificates only, no anonymous
sessions unless configured."""

from __future__ import annotations

import asyncio
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from asyncua import ua
from asyncua.client.client import Client
from asyncua.ua.attribute_ids import AttributeIds
from asyncua.ua.object_ids import ObjectIds
from asyncua.ua.uaerrors import UaError, UaStatusCodeError
from helpers.hmi_client import patient_client
from helpers.ports import free_port
from ladle_twin_msgs.msg import ChargeSummary

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.history.store import ChargeRow, History
from ladle_twin_ros.nodes.common import WRITER_QOS
from ladle_twin_ros.opcua.certs import (
    CLIENT_URI,
    TrialCertificates,
    make_trial_certificates,
    write_certificate_pair,
)
from ladle_twin_ros.opcua.deadband import deadband_exceeded
from ladle_twin_ros.opcua.hmi_server import (
    HmiServer,
    estimate_values,
    hmi_config_from_dict,
    hmi_variables,
    ladle_variables,
    load_hmi_config,
    unit_information,
)
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import CHARGES_TOPIC

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
ALARMS = {"max_pour_rate": 5000.0, "max_weight_error_percent": 5.0}



@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> TrialCertificates:
    return make_trial_certificates(tmp_path_factory.mktemp("certs"))


def _config(certs: TrialCertificates, **security: Any) -> dict[str, Any]:
    return {"endpoint": f"opc.tcp://127.0.0.1:{free_port()}/hmi", "crane": "Crane1", "alarms": dict(ALARMS),
            "security": {"certificate": str(certs.server_certificate), "private_key": str(certs.server_private_key),
                         "trusted_clients": str(certs.trusted_clients), **security}}


async def _secure_client(endpoint: str, cert: Path, key: Path, identity: bool = True) -> Client:
    client = patient_client(endpoint)
    client.application_uri = CLIENT_URI
    await client.set_security_string(f"Basic256Sha256,SignAndEncrypt,{cert},{key}")
    if identity:
        await client.load_client_certificate(str(cert))
        await client.load_private_key(key)
    return client


def _identifier(node_id: ua.NodeId | None) -> object:
    assert node_id is not None
    return node_id.Identifier


def _serve(tree: dict[str, Any], check: Any) -> None:
    async def main() -> None:
        config = hmi_config_from_dict(tree)
        server = HmiServer(config, hmi_variables(load_plant(), config.limits), ladle_variables())
        await server.start()
        try:
            await check(server, config.endpoint)
        finally:
            await server.stop()
    asyncio.run(main())


def test_trusted_client_reads_values_with_units_ranges_and_stamps(certs: TrialCertificates) -> None:
    async def check(server: HmiServer, endpoint: str) -> None:
        await server.write({"PouredMass": 123456.0, "TiltAngle": 41.5, "Alarms/PourRateHigh": True,
                            "Health/flow_nodeLevel": 1}, stamp=1000.25)
        client = await _secure_client(endpoint, certs.client_certificate, certs.client_private_key)
        async with client:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            poured = client.get_node(f"ns={idx};s=Crane1.PouredMass")
            value = await poured.read_data_value()
            assert value.Value is not None and value.Value.Value == 123456.0
            assert value.SourceTimestamp is not None and value.SourceTimestamp.timestamp() == 1000.25
            # a real AnalogItemType with the standard (ns=0) properties, as SCADA clients browse
            assert _identifier(await poured.read_type_definition()) == ObjectIds.AnalogItemType
            assert (await poured.read_data_type()).Identifier == ObjectIds.Double
            assert await poured.read_value_rank() == ua.ValueRank.Scalar
            units = await (await poured.get_child("0:EngineeringUnits")).read_value()
            assert units.DisplayName.Text == "kg" and units.UnitId == unit_information("kg").UnitId
            span = await (await poured.get_child("0:EURange")).read_value()
            assert span.Low == 0.0 and span.High > 330000.0
            tilt_units = await client.get_node(f"ns={idx};s=Crane1.TiltAngle").get_child("0:EngineeringUnits")
            assert (await tilt_units.read_value()).DisplayName.Text == "°"
            pouring = client.get_node(f"ns={idx};s=Crane1.Pouring")
            assert _identifier(await pouring.read_type_definition()) == ObjectIds.BaseDataVariableType
            assert (await pouring.read_description()).Text == "liquid stands above the pouring lip"
            assert await client.get_node(f"ns={idx};s=Crane1.Alarms.PourRateHigh").read_value() is True
            assert await client.get_node(f"ns={idx};s=Crane1.Health.flow_nodeLevel").read_value() == 1
            # not yet heard from: NaN / STALE, never a made-up zero
            measured = await client.get_node(f"ns={idx};s=Crane1.MeasuredHmMass").read_value()
            assert measured != measured
            assert await client.get_node(f"ns={idx};s=Crane1.Health.crane_model_nodeLevel").read_value() == 3
            # HMI clients read; they do not write the twin's values
            with pytest.raises(UaStatusCodeError):
                await poured.write_value(ua.DataValue(ua.Variant(0.0, ua.VariantType.Double)))
    _serve(_config(certs), check)


def test_a_deadband_an_item_cannot_have_is_refused(certs: TrialCertificates) -> None:
    """Percent of an EURange a variable has not, a negative or a > 100 % deadband: the monitored
    item is refused with the standard's status; an item's values are compared with the last one
    reported (:mod:`ladle_twin_ros.opcua.deadband`; a node-opcua client shows it in
    test_opcua_interop.py)."""
    async def check(server: HmiServer, endpoint: str) -> None:
        client = await _secure_client(endpoint, certs.client_certificate, certs.client_private_key)
        async with client:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            sub = await client.create_subscription(20, None)

            async def created(name: str, kind: int, value: float) -> str:
                params = ua.MonitoringParameters(ClientHandle=1, SamplingInterval=0.0, QueueSize=10,
                                                 Filter=ua.DataChangeFilter(ua.DataChangeTrigger.StatusValue,
                                                                            kind, value))
                request = ua.MonitoredItemCreateRequest(
                    ItemToMonitor=ua.ReadValueId(NodeId=ua.NodeId.from_string(f"ns={idx};s=Crane1.{name}"),
                                                 AttributeId=AttributeIds.Value),
                    MonitoringMode=ua.MonitoringMode.Reporting, RequestedParameters=params)
                (result,) = await sub.create_monitored_items([request])
                return result.name if isinstance(result, ua.StatusCode) else "Good"
            assert await created("PouredMass", 2, 1.0) == "Good"  # an AnalogItem: EURange
            assert await created("ChargeState", 2, 1.0) == "BadMonitoredItemFilterUnsupported"  # text, no EURange
            assert await created("PouredMass", 1, -1.0) == "BadDeadbandFilterInvalid"
            assert await created("PouredMass", 2, 150.0) == "BadDeadbandFilterInvalid"
            assert await created("PouredMass", 7, 1.0) == "BadMonitoredItemFilterUnsupported"
    _serve(_config(certs), check)
    assert deadband_exceeded(1, 0.6, 20.0, 20.5, None) is False and deadband_exceeded(1, 0.6, 20.0, 21.0, None)
    assert deadband_exceeded(2, 1.0, 20.0, 21.5, 143.0) and not deadband_exceeded(2, 1.0, 20.0, 21.4, 143.0)
    assert deadband_exceeded(1, 0.6, math.nan, 20.0, None) and not deadband_exceeded(1, 0.6, math.nan, math.nan, None)


def test_anonymous_and_untrusted_clients_are_refused(certs: TrialCertificates, tmp_path: Path) -> None:
    rogue_cert, rogue_key = write_certificate_pair(tmp_path, "rogue", CLIENT_URI, "localhost", server=False)

    async def check(server: HmiServer, endpoint: str) -> None:
        # a trusted secure channel, but an anonymous session
        anonymous = await _secure_client(endpoint, certs.client_certificate, certs.client_private_key,
                                         identity=False)
        with pytest.raises(UaStatusCodeError, match="BadIdentityTokenRejected"):
            async with anonymous:
                pass
        # Basic256Sha256 with a certificate the server does not trust
        untrusted = await _secure_client(endpoint, rogue_cert, rogue_key)
        with pytest.raises(UaStatusCodeError, match="BadCertificateUntrusted"):
            async with untrusted:
                pass
        # no security at all: the server offers no such endpoint
        with pytest.raises(UaError, match="No matching endpoints"):
            async with patient_client(endpoint):
                pass
    _serve(_config(certs), check)


def test_anonymous_and_none_only_when_configured(certs: TrialCertificates) -> None:
    async def check(server: HmiServer, endpoint: str) -> None:
        await server.write({"RemainingMass": 200000.0})
        async with patient_client(endpoint) as client:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            assert await client.get_node(f"ns={idx};s=Crane1.RemainingMass").read_value() == 200000.0
    tree = _config(certs, policies=["None"], allow_anonymous=True)
    _serve(tree, check)


def test_config_errors_are_clear(certs: TrialCertificates) -> None:
    with pytest.raises(ValueError, match="hmi-certs"):
        load_hmi_config(config_path("hmi_reference.yaml"))  # secure, and ships without certificates
    with pytest.raises(ValueError, match="no client could authenticate"):
        hmi_config_from_dict(_config(certs, policies=["None"]))
    with pytest.raises(ValueError, match="security.policies"):
        hmi_config_from_dict(_config(certs, policies=["Basic128Rsa15"]))
    tree = _config(certs)
    tree["endpoint"] = "http://127.0.0.1/hmi"
    with pytest.raises(ValueError, match="endpoint"):
        hmi_config_from_dict(tree)
    tree = _config(certs)
    del tree["alarms"]["max_pour_rate"]
    with pytest.raises(ValueError, match="max_pour_rate"):
        hmi_config_from_dict(tree)


def test_hmi_certs_command_writes_a_working_config(tmp_path: Path) -> None:
    out = subprocess.run([*CLI, "hmi-certs", str(tmp_path / "trial")], capture_output=True, text=True,
                         timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    config = load_hmi_config(tmp_path / "trial" / "hmi.yaml")
    assert config.security.policies == ("Basic256Sha256_SignAndEncrypt",)
    assert not config.security.allow_anonymous
    assert (tmp_path / "trial" / "trusted_clients" / "hmi_client_cert.der").exists()
    assert "127.0.0.1" in yaml.safe_load((tmp_path / "trial" / "hmi.yaml").read_text())["endpoint"]


def test_node_raises_inputs_stale_when_the_twin_is_silent(tmp_path: Path) -> None:
    """hmi_server_node alone, nothing publishing: InputsStale must rise from its own timer."""
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/hmi"
    tree = {"endpoint": endpoint, "crane": "Crane1", "security": {"policies": ["None"], "allow_anonymous": True},
            "alarms": {**ALARMS, "stale_after": 1.0}}
    (tmp_path / "hmi.yaml").write_text(yaml.safe_dump(tree))
    node = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.hmi_server_node", "--ros-args",
                             "-p", f"hmi_config:={tmp_path / 'hmi.yaml'}", "-r", f"__ns:=/stale_{free_port()}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    async def check() -> bool:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                async with patient_client(endpoint) as client:
                    idx = await client.get_namespace_index("urn:ladle-twin:hmi")
                    stale = client.get_node(f"ns={idx};s=Crane1.Alarms.InputsStale")
                    while time.monotonic() < deadline:
                        if await stale.read_value():
                            return True
                        await asyncio.sleep(0.2)
            except (OSError, TimeoutError):
                await asyncio.sleep(0.5)
        return False
    try:
        assert asyncio.run(check()), "InputsStale never rose with no twin output"
    finally:
        node.terminate()
        node.wait(timeout=10)


def test_the_node_shows_each_ladle_its_summaries_name(tmp_path: Path) -> None:
    """hmi_server_node hears the shift's summaries (twin/charges, transient-local): LastCharge
    names the ladle and heat, Ladles/L04/ holds its c over its two charges; Ladles/L09/ is there
    from the start, from the charge history it was given."""
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/hmi"
    ns = f"/ladles_{free_port()}"
    tree = {"endpoint": endpoint, "crane": "Crane1", "security": {"policies": ["None"], "allow_anonymous": True},
            "alarms": ALARMS}
    (tmp_path / "hmi.yaml").write_text(yaml.safe_dump(tree))
    history = tmp_path / "history.sqlite"
    with History(str(history)) as stored:
        stored.store([ChargeRow("offline", "bags/l09", f"h{k}", 1, 100.0 * k, 100.0 * k + 50.0, ladle_id="L09",
                                optimum_c=0.3, incomplete=False) for k in range(3)])
    rclpy.init()
    pub_node = rclpy.create_node("summaries", namespace=ns)
    pub = pub_node.create_publisher(ChargeSummary, CHARGES_TOPIC, WRITER_QOS[CHARGES_TOPIC])
    for k, c in ((1, 0.31), (2, 0.29)):  # kept for the HMI node, which joins after they went out
        msg = ChargeSummary(charge_id=k, ladle_id="L04", heat_id=f"H{k}", initial_mass=3e5, poured_mass=3e5,
                            mean_error_percent=0.5, mean_error_percent_first75=0.5,
                            optimum_flow_resistance_coefficient=c)
        msg.start.sec, msg.end.sec, msg.header.stamp.sec = 1000 * k, 1000 * k + 300, 1000 * k + 300
        pub.publish(msg)
    node = subprocess.Popen([sys.executable, "-m", "ladle_twin_ros.nodes.hmi_server_node", "--ros-args",
                             "-p", f"hmi_config:={tmp_path / 'hmi.yaml'}", "-p", f"history:={history}",
                             "-r", f"__ns:={ns}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    async def check() -> dict[str, Any]:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            rclpy.spin_once(pub_node, timeout_sec=0.0)
            try:
                async with patient_client(endpoint) as client:
                    idx = await client.get_namespace_index("urn:ladle-twin:hmi")
                    while time.monotonic() < deadline:
                        if await client.get_node(f"ns={idx};s=Crane1.ChargeCount").read_value() == 2:
                            return {name: await client.get_node(f"ns={idx};s=Crane1.{name}").read_value()
                                    for name in ("LastCharge.LadleId", "LastCharge.HeatId", "Ladles.L04.Charges",
                                                 "Ladles.L04.OptimumC", "Ladles.L04.CDrift", "Ladles.L09.Charges")}
                        await asyncio.sleep(0.2)
            except (OSError, TimeoutError):
                await asyncio.sleep(0.5)
        return {}
    try:
        seen = asyncio.run(check())
    finally:
        node.terminate()
        node.wait(timeout=10)
        pub_node.destroy_node()
        rclpy.shutdown()
    assert seen == {"LastCharge.LadleId": "L04", "LastCharge.HeatId": "H2", "Ladles.L04.Charges": 2,
                    "Ladles.L04.OptimumC": 0.29, "Ladles.L04.CDrift": False, "Ladles.L09.Charges": 3}


def test_the_online_estimate_reads_with_its_units(certs: TrialCertificates) -> None:
    """twin/flow_estimate's values as the HMI node writes them (estimate_values): c, its sigma,
    the predictions in kg and s; a time to empty of inf ("never") stays inf."""
    values = estimate_values(0.41, 0.012, math.radians(-1.2), 0.37, 200000.0, 150000.0, math.inf, 310000.0)
    assert values["Estimate/PouredFraction"] == pytest.approx(37.0)
    assert values["Estimate/TiltOffset"] == pytest.approx(-1.2)

    async def check(server: HmiServer, endpoint: str) -> None:
        await server.write(values, stamp=2000.0)
        client = await _secure_client(endpoint, certs.client_certificate, certs.client_private_key)
        async with client:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            c = client.get_node(f"ns={idx};s=Crane1.Estimate.C")
            assert await c.read_value() == 0.41
            assert (await (await c.get_child("0:EngineeringUnits")).read_value()).DisplayName.Text == "1"
            empty = client.get_node(f"ns={idx};s=Crane1.Estimate.TimeToEmpty")
            assert await empty.read_value() == math.inf
            assert (await (await empty.get_child("0:EngineeringUnits")).read_value()).DisplayName.Text == "s"
            in30 = await client.get_node(f"ns={idx};s=Crane1.Estimate.RemainingMassIn30s").read_value()
            assert in30 == 150000.0
    _serve(_config(certs), check)


def test_a_ladle_gets_its_object_when_the_shift_first_names_it(certs: TrialCertificates) -> None:
    """Ladles/<id>/ is made on the first summary of that ladle: its c, its next charge's c, the
    drift alarm, its charges; written again, the same nodes."""
    async def check(server: HmiServer, endpoint: str) -> None:
        await server.write({"Ladles/L04/OptimumC": 0.27, "Ladles/L04/NextC": 0.25, "Ladles/L04/CDrift": True,
                            "Ladles/L04/Charges": 4}, stamp=3000.0)
        await server.write({"Ladles/L04/Charges": 5, "Ladles/L:07/CDrift": False})
        with pytest.raises(KeyError):
            await server.write({"Ladles/L04/Nonsense": 1.0})
        client = await _secure_client(endpoint, certs.client_certificate, certs.client_private_key)
        async with client:
            idx = await client.get_namespace_index("urn:ladle-twin:hmi")
            drift = client.get_node(f"ns={idx};s=Crane1.Ladles.L04.CDrift")
            assert await drift.read_value() is True
            assert (await drift.read_data_type()).Identifier == ObjectIds.Boolean
            assert await client.get_node(f"ns={idx};s=Crane1.Ladles.L04.Charges").read_value() == 5
            c = client.get_node(f"ns={idx};s=Crane1.Ladles.L04.OptimumC")
            assert await c.read_value() == 0.27
            assert _identifier(await c.read_type_definition()) == ObjectIds.AnalogItemType
            ladles = client.get_node(f"ns={idx};s=Crane1.Ladles")
            names = [(await n.read_browse_name()).Name for n in await ladles.get_children()]
            assert sorted(names) == ["L04", "L:07"]
    _serve(_config(certs), check)


def test_every_value_a_crane_view_writes_is_a_variable_of_the_hmi() -> None:
    """core.hmi_view names the HMI's variables and levels as hmi_variables and the nodes do."""
    from ladle_twin_ros.core.alarms import AlarmLimits
    from ladle_twin_ros.core.hmi_view import ERROR_LEVEL, STALE_LEVEL, CraneView
    from ladle_twin_ros.nodes.common import ERROR, STALE

    assert (ERROR_LEVEL, STALE_LEVEL) == (ERROR, STALE)
    plant = load_plant()
    limits = AlarmLimits(5000.0, 5.0, 2.0, 3.0)
    view = CraneView(plant, limits)
    written = {**view.pour(1.0, 0.5, 100.0, 1e3, 299e3, 300e3, True, 1, 0.0),
               **view.comparison(1.0, 3e5, 3e5, 0.1, 0.1, 0.1, 0.0),
               **view.summary(1, 0.0, 3e5, 3e5, 0.1, 0.1, 0.3, False, ladle_id="L04"),
               **view.cells(1.0, 2e5, 2e5), **view.health([("flow_node", 0, "running")], 0.0),
               **view.check_stale(100.0)}
    names = {v.path for v in hmi_variables(plant, limits)} | {f"Ladles/L04/{v.path}" for v in ladle_variables()}
    assert set(written) - names == set() and {f"Ladles/L04/{v.path}" for v in ladle_variables()} <= set(written)
