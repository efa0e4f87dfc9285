"""The twin's OPC UA server for plant HMI/SCADA (asyncua; no rclpy here).

One object per crane under Objects (the config's ``crane``, or each of its ``cranes``),
holding AnalogItemType variables with the properties EngineeringUnits (UNECE codes) and
EURange, alarm flags and node health:

    <crane>/TiltAngle, PourRate, PouredMass, RemainingMass, InitialMass,
            MeasuredHmMass, SimulatedHmMass, WeightError, MeanWeightError,
            MeanWeightErrorFirst75, Pouring, MainHoistLoad, AuxHoistLoad
    <crane>/ChargeId, ChargeCount, ChargeState
    <crane>/LastCharge/ChargeId, LadleId, HeatId, InitialMass, PouredMass, MeanWeightError,
            MeanWeightErrorFirst75, OptimumC, Incomplete, JoinedMidCharge
    <crane>/Estimate/C, CSigma, TiltOffset, PouredFraction, RemainingMassIn10s,
            RemainingMassIn30s, TimeToEmpty, FinalPouredMassIfStopped (with --estimate-c)
    <crane>/Friction/<joint>Torque
    <crane>/Ladles/<id>/OptimumC, NextC, CDrift, Charges (made as the shift names each ladle)
    <crane>/Alarms/PourRateHigh, WeightErrorHigh, InputsStale, TwinFault
    <crane>/Health/<node>Level (0 OK, 1 WARN, 2 ERROR, 3 STALE), <node>Message

NodeIds are strings ``ns=<ns>;s=<crane>.<path with dots>`` (e.g.
``ChargingCrane1.Alarms.PourRateHigh``) so SCADA tag lists can name them.
Secure by default (:mod:`ladle_twin_ros.opcua.security`): only Basic256Sha256
(SignAndEncrypt) endpoints, client certificates checked against a trusted folder, no
anonymous sessions; the None policy and anonymous access only when the config lists them.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast
from urllib.parse import urlparse

from asyncua import ua
from asyncua.common.node import Node
from asyncua.server.server import Server
from asyncua.ua.object_ids import ObjectIds

from ladle_twin_ros.core.alarms import AlarmLimits
from ladle_twin_ros.core.hmi_view import LADLES
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, yaml_mapping
from ladle_twin_ros.opcua.deadband import use_conformant_deadbands
from ladle_twin_ros.opcua.security import (
    ServerSecurity,
    secure_server,
    server_security_from_dict,
    start_server,
)
from ladle_twin_ros.topics import PLC_BRIDGE_NODE, TWIN_NODES, normalize_namespace

# UNECE Rec. 20 codes, as OPC UA Part 8 (5.6.3) asks for EUInformation.
UNITS = {
    "deg": ("DD", "°", "degree (unit of angle)"),
    "kg": ("KGM", "kg", "kilogram"),
    "kg/s": ("KGS", "kg/s", "kilogram per second"),
    "%": ("P1", "%", "percent"),
    "N.m": ("NU", "N·m", "newton metre"),
    "1": ("C62", "1", "one (dimensionless)"),
    "s": ("SEC", "s", "second"),
}
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"
HEALTH_NODES = (*TWIN_NODES, PLC_BRIDGE_NODE)  # whose /diagnostics the HMI shows
VARIANT_TYPES = {"analog": ua.VariantType.Double, "bool": ua.VariantType.Boolean,
                 "level": ua.VariantType.Int32, "text": ua.VariantType.String, "count": ua.VariantType.UInt32}
DATA_TYPES = {"analog": ObjectIds.Double, "bool": ObjectIds.Boolean, "level": ObjectIds.Int32,
              "text": ObjectIds.String, "count": ObjectIds.UInt32}


def _standard_node(identifier: int) -> ua.NodeId:
    """A node of the OPC UA namespace (ns=0)."""
    return ua.NodeId(ua.Int32(identifier))


@dataclass(frozen=True)
class HmiCrane:
    """A crane object of the server and the twin graph that feeds it."""

    name: str  # the object under Objects; NodeIds "<name>.<path>"
    namespace: str = ""  # its graph's ROS namespace ("/crane1"); "": the HMI node's own


@dataclass(frozen=True)
class HmiConfig:
    endpoint: str
    cranes: tuple[HmiCrane, ...]
    limits: AlarmLimits
    security: ServerSecurity = field(default_factory=ServerSecurity)
    application_uri: str = "urn:ladle-twin:hmi-server"
    namespace_uri: str = "urn:ladle-twin:hmi"


def hmi_config_from_dict(tree: dict[str, Any], base: Path = Path()) -> HmiConfig:
    """Check and build the HMI config; file paths are relative to ``base``."""
    where = "HMI config"
    endpoint = str(tree.get("endpoint", ""))
    url = urlparse(endpoint)
    if url.scheme != "opc.tcp" or not url.hostname or url.port is None:
        raise InputError(f"{where}: endpoint must look like opc.tcp://127.0.0.1:4850/path, got {endpoint!r}")
    cranes = _cranes(tree, where)
    security = server_security_from_dict(tree.get("security") or {}, base, where,
                                         "`ladle-twin hmi-certs DIR` makes a self-signed set for trials")
    alarms = tree.get("alarms") or {}
    try:
        limits = AlarmLimits(float(alarms["max_pour_rate"]), float(alarms["max_weight_error_percent"]),
                             float(alarms.get("hold_time", 1.0)), float(alarms.get("stale_after", 5.0)))
    except KeyError as exc:
        raise InputError(f"{where}: alarms.{exc.args[0]} is required") from None
    return HmiConfig(endpoint, cranes, limits, security,
                     str(tree.get("application_uri", "urn:ladle-twin:hmi-server")),
                     str(tree.get("namespace_uri", "urn:ladle-twin:hmi")))


def _crane_name(value: object, where: str) -> str:
    name = str(value or "")
    if not name.isidentifier():
        raise InputError(f"{where} must be a plain name (letters, digits, _), got {name!r}")
    return name


def _cranes(tree: dict[str, Any], where: str) -> tuple[HmiCrane, ...]:
    """``crane: Name`` (one crane, fed from the HMI node's own namespace) or ``cranes:`` a list of
    ``{name, namespace}`` (one server for the cranes of a melt shop, each from its namespace)."""
    if "cranes" not in tree:
        return (HmiCrane(_crane_name(tree.get("crane"), f"{where}: crane")),)
    if "crane" in tree:
        raise InputError(f"{where}: give crane (one crane, from the node's own namespace) or cranes (a list "
                         "of name and namespace), not both")
    items = tree["cranes"]
    if not isinstance(items, list) or not items:
        raise InputError(f"{where}: cranes must be a list of {{name, namespace}}, got {items!r}")
    cranes = []
    for k, item in enumerate(items):
        at = f"{where}: cranes[{k}]"
        if not isinstance(item, dict) or set(item) != {"name", "namespace"}:
            raise InputError(f"{at} must be a mapping of name and namespace, got {item!r}")
        try:
            namespace = normalize_namespace(str(item["namespace"]))
        except InputError as exc:
            raise InputError(f"{at}.namespace: {exc}") from None
        cranes.append(HmiCrane(_crane_name(item["name"], f"{at}.name"), namespace))
    for key in ("name", "namespace"):
        values = [getattr(c, key) for c in cranes]
        twice = sorted({v for v in values if values.count(v) > 1})
        if twice:
            raise InputError(f"{where}: cranes must have distinct {key}s; {', '.join(twice)} more than once")
    return tuple(cranes)


def load_hmi_config(path: Path) -> HmiConfig:
    return hmi_config_from_dict(yaml_mapping(path, "HMI config"), Path(path).resolve().parent)


VariableKind = Literal["analog", "bool", "level", "text", "count"]


@dataclass(frozen=True)
class Variable:
    path: str  # under the crane object, "/"-separated
    kind: VariableKind
    unit: str = ""
    low: float = 0.0
    high: float = 0.0
    description: str = ""


def hmi_variables(plant: Plant, limits: AlarmLimits) -> tuple[Variable, ...]:
    """The address space of one crane; ranges from the plant (EURange = the expected span)."""
    mass_high = 1.5 * plant.hm_mass
    load_high = 2.0 * (plant.hm_mass + plant.ladle.empty_mass)
    crane = plant.crane
    analog = [
        Variable("TiltAngle", "analog", "deg", math.degrees(crane.min_tilt), math.degrees(crane.max_tilt),
                 "ladle tilt, ladle rotation plus main hook swing (twin/pour)"),
        Variable("PourRate", "analog", "kg/s", 0.0, 2.0 * limits.max_pour_rate, "hot-metal flow rate"),
        Variable("PouredMass", "analog", "kg", 0.0, mass_high, "hot metal poured since charge start"),
        Variable("RemainingMass", "analog", "kg", 0.0, mass_high, "hot metal left in the ladle (twin)"),
        Variable("InitialMass", "analog", "kg", 0.0, mass_high, "hot metal at charge start (weighed)"),
        Variable("MeasuredHmMass", "analog", "kg", 0.0, mass_high, "hot metal from the load cells"),
        Variable("SimulatedHmMass", "analog", "kg", 0.0, mass_high, "hot metal the twin holds"),
        Variable("WeightError", "analog", "%", 0.0, 100.0, "|measured - simulated| / measured, gross"),
        Variable("MeanWeightError", "analog", "%", 0.0, 100.0, "mean over the pour so far"),
        Variable("MeanWeightErrorFirst75", "analog", "%", 0.0, 100.0, "mean until 25 % of the HM remains"),
        Variable("MainHoistLoad", "analog", "kg", 0.0, load_high, "main hoist load cell"),
        Variable("AuxHoistLoad", "analog", "kg", 0.0, load_high, "aux hoist load cell"),
        Variable("Pouring", "bool", description="liquid stands above the pouring lip"),
    ]
    shift = [
        Variable("ChargeId", "count", description="the charge of the day on the hooks (twin/pour charge_id)"),
        Variable("ChargeCount", "count", description="charges finished since the start (twin/charges)"),
        Variable("ChargeState", "text",
                 description="no ladle, ladle hooked, weighed, pouring, returned, setting down"),
        Variable("LastCharge/ChargeId", "count", description="the last finished charge"),
        Variable("LastCharge/LadleId", "text",
                 description="its ladle, as the plant's ladle tracking named it (empty: not known)"),
        Variable("LastCharge/HeatId", "text", description="the heat it carried (empty: not known)"),
        Variable("LastCharge/InitialMass", "analog", "kg", 0.0, mass_high, "its hot metal, weighed"),
        Variable("LastCharge/PouredMass", "analog", "kg", 0.0, mass_high, "hot metal the twin poured"),
        Variable("LastCharge/MeanWeightError", "analog", "%", 0.0, 100.0, "its mean error over the pour"),
        Variable("LastCharge/MeanWeightErrorFirst75", "analog", "%", 0.0, 100.0,
                 "its mean error until 25 % of the HM remained"),
        Variable("LastCharge/OptimumC", "analog", "1", 0.0, 1.0,
                 "the flow resistance coefficient c that fits it best (NaN: no fit)"),
        Variable("LastCharge/Incomplete", "bool", description="the stream ended mid-pour"),
        Variable("LastCharge/JoinedMidCharge", "bool",
                 description="the twin joined it mid-pour: InitialMass is the hot metal left then, "
                             "not weighed"),
    ]
    estimate = [
        Variable("Estimate/C", "analog", "1", 0.0, 1.0, "flow resistance coefficient c estimated online"),
        Variable("Estimate/CSigma", "analog", "1", 0.0, 1.0, "its standard deviation"),
        Variable("Estimate/TiltOffset", "analog", "deg", -10.0, 10.0,
                 "the measured tilt's offset (0 unless estimated)"),
        Variable("Estimate/PouredFraction", "analog", "%", 0.0, 100.0,
                 "of the charge, as the estimator sees it"),
        Variable("Estimate/RemainingMassIn10s", "analog", "kg", 0.0, mass_high,
                 "hot metal predicted 10 s on, the tilt going on at its rate"),
        Variable("Estimate/RemainingMassIn30s", "analog", "kg", 0.0, mass_high, "predicted 30 s on"),
        Variable("Estimate/TimeToEmpty", "analog", "s", 0.0, 600.0,
                 "until 1 % of the charge is left at the current tilt rate (inf: never)"),
        Variable("Estimate/FinalPouredMassIfStopped", "analog", "kg", 0.0, mass_high,
                 "hot metal poured in all if the tilt stopped now"),
    ]
    torque_high = 1e7
    friction = [Variable(f"Friction/{j.name}Torque", "analog", "N.m", -torque_high, torque_high,
                         f"friction torque of {j.name} (Eq. 1)") for j in plant.joints]
    alarms = [
        Variable("Alarms/PourRateHigh", "bool",
                 description=f"pour rate above {limits.max_pour_rate:g} kg/s for {limits.hold_time:g} s"),
        Variable("Alarms/WeightErrorHigh", "bool",
                 description=f"weight error above {limits.max_weight_error_percent:g} % for "
                             f"{limits.hold_time:g} s"),
        Variable("Alarms/InputsStale", "bool",
                 description=f"no twin output for {limits.stale_after:g} s, or a node reports STALE"),
        Variable("Alarms/TwinFault", "bool", description="a twin node reports ERROR"),
    ]
    health = [v for node in HEALTH_NODES for v in (
        Variable(f"Health/{node}Level", "level", description=f"{node}: 0 OK, 1 WARN, 2 ERROR, 3 STALE"),
        Variable(f"Health/{node}Message", "text", description=f"{node} diagnostics message"))]
    return tuple(analog + shift + estimate + friction + alarms + health)


def ladle_variables() -> tuple[Variable, ...]:
    """A ladle's variables under ``Ladles/<id>/`` (core.hmi_view.LADLE_VALUES), made when a
    summary first names it."""
    return (Variable("OptimumC", "analog", "1", 0.0, 1.0, "the optimum c of its latest complete charge"),
            Variable("NextC", "analog", "1", 0.0, 1.0,
                     "the c its next charge pours with (its recent mean, or its falling trend)"),
            Variable("CDrift", "bool", description="its c falls from charge to charge: lip building up "
                                                    "(CUSUM, docs/history.md)"),
            Variable("Charges", "count", description="its complete charges heard this shift"))


def estimate_values(c: float, c_sigma: float, tilt_offset: float, poured_fraction: float, in_10s: float,
                    in_30s: float, time_to_empty: float, final_if_stopped: float) -> dict[str, float]:
    """The Estimate/ variables of a twin/flow_estimate (SI in, the HMI's units out)."""
    return {"Estimate/C": c, "Estimate/CSigma": c_sigma, "Estimate/TiltOffset": math.degrees(tilt_offset),
            "Estimate/PouredFraction": 100.0 * poured_fraction, "Estimate/RemainingMassIn10s": in_10s,
            "Estimate/RemainingMassIn30s": in_30s, "Estimate/TimeToEmpty": time_to_empty,
            "Estimate/FinalPouredMassIfStopped": final_if_stopped}


def unit_information(unit: str) -> ua.EUInformation:
    code, symbol, name = UNITS[unit]
    unit_id = 0
    for ch in code:  # OPC UA Part 8: the UNECE code's characters packed into an Int32
        unit_id = (unit_id << 8) | ord(ch)
    return ua.EUInformation(NamespaceUri=UNECE_NAMESPACE, UnitId=unit_id,
                            DisplayName=ua.LocalizedText(symbol), Description=ua.LocalizedText(name))


# NaN until the twin has said something; health STALE until the node is heard from
INITIAL = {"analog": math.nan, "bool": False, "level": 3, "text": "not heard from yet", "count": 0}


def utc_datetime(seconds: float) -> ua.DateTime:
    """Unix time as the OPC UA DateTime asyncua takes (an aware UTC datetime)."""
    return cast(ua.DateTime, datetime.datetime.fromtimestamp(seconds, datetime.UTC))


def _node_id(name: str, idx: int) -> ua.NodeId:
    return ua.NodeId(ua.String(name), ua.Int16(idx))


async def _add_variable(parent: Node, var: Variable, node_id: ua.NodeId, name: ua.QualifiedName) -> Node:
    """A read-only scalar variable; an analog one is an AnalogItemType instance (Part 8, 5.3.2)
    with the standard properties 0:EURange and 0:EngineeringUnits, as SCADA clients browse them."""
    value = ua.Variant(INITIAL[var.kind], VARIANT_TYPES[var.kind])
    item = ua.AddNodesItem()
    item.RequestedNewNodeId = node_id
    item.BrowseName = name
    item.NodeClass = ua.NodeClass.Variable
    item.ParentNodeId = parent.nodeid
    item.ReferenceTypeId = _standard_node(ObjectIds.HasComponent)
    item.TypeDefinition = _standard_node(ObjectIds.AnalogItemType if var.kind == "analog"
                                    else ObjectIds.BaseDataVariableType)
    attrs = ua.VariableAttributes()
    attrs.DisplayName = ua.LocalizedText(name.Name)
    attrs.Description = ua.LocalizedText(var.description)
    attrs.DataType = _standard_node(DATA_TYPES[var.kind])
    attrs.Value = value
    attrs.ValueRank = ua.ValueRank.Scalar
    attrs.AccessLevel = attrs.UserAccessLevel = ua.AccessLevel.CurrentRead.mask
    item.NodeAttributes = attrs
    (result,) = await parent.session.add_nodes([item])
    result.StatusCode.check()
    node = parent.new_node(parent.session, result.AddedNodeId)
    if var.kind == "analog":
        for prop, prop_value in (("EURange", ua.Range(var.low, var.high)),
                                 ("EngineeringUnits", unit_information(var.unit))):
            await node.add_property(_node_id(f"{node_id.Identifier!s}.{prop}", node_id.NamespaceIndex),
                                    ua.QualifiedName(prop, 0), prop_value)
    return node


class HmiServer:
    """asyncua server holding each crane's variables; :meth:`write` updates them."""

    def __init__(self, config: HmiConfig, variables: tuple[Variable, ...],
                 per_ladle: tuple[Variable, ...] = ()) -> None:
        self.config = config
        self.variables = {v.path: v for v in variables}
        self.per_ladle = {v.path: v for v in per_ladle}  # made under Ladles/<id>/ as ladles come
        self.server = Server()
        self._nodes: dict[tuple[str, str], Any] = {}  # by (crane, path)
        self._folders: dict[str, dict[str, Any]] = {}  # by crane: its folders by path
        self._idx = 0

    async def start(self) -> None:
        cfg = self.config
        server = self.server
        use_conformant_deadbands()  # SCADA clients subscribe to analog values with deadbands
        await server.init()
        server.set_endpoint(cfg.endpoint)
        server.set_server_name(f"ladle_twin HMI ({', '.join(c.name for c in cfg.cranes)})")
        await server.set_application_uri(cfg.application_uri)
        await secure_server(server, cfg.security)
        self._idx = idx = await server.register_namespace(cfg.namespace_uri)
        for crane in (c.name for c in cfg.cranes):
            self._folders[crane] = {"": await server.nodes.objects.add_object(_node_id(crane, idx), crane)}
            for var in self.variables.values():
                await self._add(crane, var)
        await start_server(server)

    async def _add(self, crane: str, var: Variable) -> None:
        """``var`` under ``crane``'s object, in its folders (made as needed)."""
        folders, idx = self._folders[crane], self._idx
        parent_path, _, name = var.path.rpartition("/")
        for depth in range(1, parent_path.count("/") + 2) if parent_path else ():
            path = "/".join(parent_path.split("/")[:depth])
            if path not in folders:
                above, _, folder = path.rpartition("/")
                folders[path] = await folders[above].add_object(
                    _node_id(f"{crane}.{path.replace('/', '.')}", idx), ua.QualifiedName(folder, 0))
        node_id = _node_id(f"{crane}.{var.path.replace('/', '.')}", idx)
        self._nodes[crane, var.path] = await _add_variable(folders[parent_path], var, node_id,
                                                           ua.QualifiedName(name, idx))

    async def _variable(self, crane: str, path: str) -> Variable:
        """The variable at ``path``: one of the address space's, or a ladle's (made on first use)."""
        if path in self.variables:
            return self.variables[path]
        folder, _, value = path.rpartition("/")
        template = self.per_ladle.get(value)
        if not folder.startswith(LADLES + "/") or template is None:
            raise KeyError(path)
        var = dataclasses.replace(template, path=path)
        if (crane, path) not in self._nodes:
            await self._add(crane, var)
        return var

    async def write(self, values: dict[str, Any], stamp: float | None = None,
                    crane: str | None = None) -> None:
        """Set variables of ``crane`` (default: the first) by path; ``stamp`` (s since the epoch)
        becomes their SourceTimestamp."""
        name = crane if crane is not None else self.config.cranes[0].name
        now = utc_datetime(time.time())
        source = utc_datetime(stamp) if stamp is not None else now
        for path, value in values.items():
            kind = (await self._variable(name, path)).kind
            variant = ua.Variant(float(value) if kind == "analog" else value, VARIANT_TYPES[kind])
            await self._nodes[name, path].write_value(ua.DataValue(variant, SourceTimestamp=source,
                                                                   ServerTimestamp=now))

    async def stop(self) -> None:
        await self.server.stop()
