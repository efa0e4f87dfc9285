"""The twin nodes' parameters: one typed set, the only place their names, defaults and checks
are written (no rclpy here).

``config/twin.yaml`` (ROS ``node_name: ros__parameters:`` form) loads into :class:`TwinParams`;
each node declares its ROS parameters from its dataclass's fields and defaults and checks the
values it got with the same rules (:func:`node_params`); the offline pipeline and the lockstep
player take their rates from the same object, so a ``--params`` file changes all of them alike.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal, TypeVar, get_type_hints

from ladle_twin_ros.core.friction import check_time_step
from ladle_twin_ros.core.pour_control import ControllerSettings
from ladle_twin_ros.core.validation import InputError, yaml_mapping
from ladle_twin_ros.topics import normalize_namespace

Mode = Literal["angle", "hoist"]
# parameters every ROS node has; a params file may set them, they are not the twin's
ROS_PARAMETERS = ("use_sim_time",)


@dataclass(frozen=True)
class NodeParams:
    """What every twin node has."""

    plant_file: str = ""  # "": the shipped config/reference_plant.yaml
    stale_timeout: float = 5.0  # s of wall time without an expected input -> STALE
    diagnostics_period: float = 1.0  # s
    reject_warn_hold: float = 30.0  # s of WARN after the last dropped sample
    state_dir: str = ""  # where a node keeps its state across a restart ("": nothing is kept)
    # s of wall time without load cells after which a node that follows them (a new ladle there
    # changes what a sample stamped past them means) takes them as lost and goes on without them
    cells_wait: float = 1.0

    def check(self) -> None:
        for name in ("stale_timeout", "diagnostics_period", "reject_warn_hold", "cells_wait"):
            _positive(self, name)


@dataclass(frozen=True)
class CraneModelParams(NodeParams):
    time_step: float = 0.001  # s, PyBullet fixed step (<= 5 ms: explicit Eq. 1 friction)
    publish_period: float = 0.1  # s, twin/joint_states
    command_latency: float = 0.2  # s the model trails the clock, so late commands act at their stamps
    # the crane in a TF tree shared with other cranes: "crane1/" before each link's frame, its
    # bridge this far along the runway (world y, m)
    frame_prefix: str = ""
    runway_position: float = 0.0
    # flow_node's (FOLLOWS): in hoist mode the model steps on from a state of a weighed charge only
    # with the flow's HM and the friction estimator's terms for it (core.shadow_crane)
    mode: Mode = "angle"
    weigh_window: float = 5.0  # s

    def check(self) -> None:
        super().check()
        check_time_step(self.time_step)
        _check_mode(self.mode)
        _positive(self, "weigh_window")
        _positive(self, "publish_period")
        if not (math.isfinite(self.command_latency) and self.command_latency >= 0.0):
            raise InputError(f"command_latency must be >= 0 s, got {self.command_latency!r}")
        if self.frame_prefix and not re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*/)+", self.frame_prefix):
            raise InputError(f"frame_prefix must be names each ending in '/' (crane1/), got "
                             f"{self.frame_prefix!r}")
        if not math.isfinite(self.runway_position):
            raise InputError(f"runway_position must be finite, got {self.runway_position!r}")


@dataclass(frozen=True)
class FrictionParams(NodeParams):
    publish_period: float = 0.2  # s, twin/friction in angle mode (the terms change slowly with tilt and HM)
    mode: Mode = "angle"  # flow_node's (FOLLOWS): in hoist mode it answers each pour state instead

    def check(self) -> None:
        super().check()
        _positive(self, "publish_period")
        _check_mode(self.mode)


@dataclass(frozen=True)
class FlowParams(NodeParams):
    mode: Mode = "angle"  # angle: crane/ladle_angle drives the flow; hoist: twin/joint_states
    flow_resistance_coefficient: float = -1.0  # <= 0: the plant's
    initial_hm_mass: float = -1.0  # kg; <= 0: weigh the charge from the load cells
    weigh_window: float = 5.0  # s of load cells at the charge's start whose median is its HM mass
    integration_step: float = 0.01  # s
    publish_every: int = 10  # publish every n-th integration step and each tilt sample's last
    adapt_c: bool = False  # follow estimator_node's c (twin/flow_estimate) during the pour
    # history_node's (FOLLOWS): with a charge history, a known ladle's charge pours at the ladle's
    # own c (core.ladles.charge_c), from the history at the start and, with learn_ladle_c, the
    # twin's own charges as they finish (twin/charges; a replay does not: its result is the bag's)
    history: str = ""
    learn_ladle_c: bool = True

    def check(self) -> None:
        super().check()
        _check_mode(self.mode)
        _check_coefficient(self.flow_resistance_coefficient)
        if not math.isfinite(self.initial_hm_mass):
            raise InputError(f"initial_hm_mass must be finite, got {self.initial_hm_mass!r}")
        _positive(self, "weigh_window")
        if not (math.isfinite(self.integration_step) and 0.0 < self.integration_step <= 0.1):
            raise InputError(f"integration_step must be in (0, 0.1] s, got {self.integration_step!r}")
        if self.publish_every < 1:
            raise InputError(f"publish_every must be >= 1, got {self.publish_every!r}")

    @property
    def publish_period(self) -> float:
        """s of pour between twin/pour messages at most (hoist mode: also one per crane state)."""
        return self.integration_step * self.publish_every

    def coefficient(self, plant_c: float) -> float:
        return _coefficient(self.flow_resistance_coefficient, plant_c)


@dataclass(frozen=True)
class ComparatorParams(NodeParams):
    pass


@dataclass(frozen=True)
class EstimatorParams(NodeParams):
    """estimator_node (optional: ``--estimate-c``): c online, an extended Kalman filter
    (core.flow_estimator)."""

    flow_resistance_coefficient: float = -1.0  # the prior; <= 0: the plant's
    weigh_window: float = 5.0  # s; from a params file: flow_node's unless given (then the same)
    estimate_tilt_offset: bool = False  # estimate the measured tilt's offset with c
    publish_every: int = 5  # publish every n-th estimate, with its predictions (2 Hz at 10 Hz load cells)

    def check(self) -> None:
        super().check()
        _check_coefficient(self.flow_resistance_coefficient)
        _positive(self, "weigh_window")
        if self.publish_every < 1:
            raise InputError(f"publish_every must be >= 1, got {self.publish_every!r}")

    def coefficient(self, plant_c: float) -> float:
        return _coefficient(self.flow_resistance_coefficient, plant_c)


_CONTROL = ControllerSettings()  # the controller's defaults, its node's too


@dataclass(frozen=True)
class PourControllerParams(NodeParams):
    """pour_controller_node: a target flow held by the tilt (core.pour_control)."""

    max_pour_rate: float = _CONTROL.max_pour_rate  # kg/s never asked for; the flow held above it: tilt back
    ramp_s: float = _CONTROL.ramp_s  # s from the flow's start to the target rate
    gain: float = _CONTROL.gain  # 1/s: kg/s of correction per kg of poured-mass error
    stale_after: float = _CONTROL.stale_after  # s of wall time without the twin's pour state: tilt back
    tick_period: float = 0.1  # s between hoist commands
    # c when no online estimate comes (twin/flow_estimate); <= 0: the plant's
    flow_resistance_coefficient: float = -1.0

    def check(self) -> None:
        super().check()
        self.settings()
        _positive(self, "tick_period")
        _check_coefficient(self.flow_resistance_coefficient)

    def settings(self) -> ControllerSettings:
        return ControllerSettings(self.max_pour_rate, self.ramp_s, self.gain, self.stale_after)

    def coefficient(self, plant_c: float) -> float:
        return _coefficient(self.flow_resistance_coefficient, plant_c)


@dataclass(frozen=True)
class PlcBridgeParams(NodeParams):
    plc_config: str = ""  # the PLC tag map YAML ("": config/plc_reference.yaml)


@dataclass(frozen=True)
class HmiServerParams(NodeParams):
    hmi_config: str = ""  # the HMI server YAML ("": config/hmi_reference.yaml)
    history: str = ""  # a charge history: its known ladles' Ladles/<id>/ from the start (run --history)


@dataclass(frozen=True)
class HistoryParams(NodeParams):
    history: str = ""  # the charge history: an SQLite file's path or postgresql://... (docs/history.md)
    # charges not stored yet while the database is away ("": <state_dir>/history_pending.jsonl)
    pending_file: str = ""
    retry_period: float = 2.0  # s of wall time between tries while charges are pending

    def check(self) -> None:
        super().check()
        _positive(self, "retry_period")


@dataclass(frozen=True)
class FoxgloveParams(NodeParams):
    host: str = "127.0.0.1"  # the WebSocket server's address (loopback unless set)
    port: int = 8765
    cranes: str = ""  # the cranes' namespaces, comma-separated ("/crane1,/crane2"); "": its own

    def check(self) -> None:
        super().check()
        if not 0 <= self.port <= 65535:
            raise InputError(f"port must be in [0, 65535], got {self.port!r}")
        self.crane_namespaces()

    def crane_namespaces(self) -> tuple[str, ...]:
        return tuple(normalize_namespace(ns) for ns in self.cranes.split(",") if ns.strip())


@dataclass(frozen=True)
class TwinParams:
    """The twin nodes' parameters, by node name (the estimator's and the pour controller's too:
    they are started on request)."""

    crane_model_node: CraneModelParams = CraneModelParams()
    friction_node: FrictionParams = FrictionParams()
    flow_node: FlowParams = FlowParams()
    comparator_node: ComparatorParams = ComparatorParams()
    estimator_node: EstimatorParams = EstimatorParams()
    pour_controller_node: PourControllerParams = PourControllerParams()
    history_node: HistoryParams = HistoryParams()  # the charge history of run/replay/calibrate

    def with_values(self, node: str, **values: Any) -> TwinParams:
        """A copy with ``values`` set on ``node`` (checked), and on the nodes that follow it in them."""
        current = getattr(self, node)
        changed = node_params(type(current), {**dataclasses.asdict(current), **values}, node)
        out = dataclasses.replace(self, **{node: changed})
        for (follower, name), leader in FOLLOWS.items():
            if leader == node and name in values:
                out = out.with_values(follower, **{name: values[name]})
        return out

    def overrides(self) -> dict[str, dict[str, str]]:
        """What differs from the defaults, per node, as ``-p name:=value`` strings."""
        out: dict[str, dict[str, str]] = {}
        for f in fields(self):
            params, default = getattr(self, f.name), type(getattr(self, f.name))()
            changed = {g.name: _ros_value(getattr(params, g.name)) for g in fields(params)
                       if getattr(params, g.name) != getattr(default, g.name)}
            if changed:
                out[f.name] = changed
        return out


DEFAULTS = TwinParams()  # the shipped config/twin.yaml holds these
# parameters a node takes from another, as both run by one rule on the same charge: (node, name)
# -> the node it follows. From a params file: the leader's unless given (then it must be the same).
FOLLOWS = {("estimator_node", "weigh_window"): "flow_node",  # both weigh the charge
           ("crane_model_node", "weigh_window"): "flow_node",  # it knows when the flow answers it
           ("crane_model_node", "mode"): "flow_node",  # hoist: it waits for the flow's answers
           ("friction_node", "mode"): "flow_node",  # hoist: it answers the flow's pour states
           ("flow_node", "history"): "history_node"}  # the ladles' c from the charges it stores
P = TypeVar("P", bound=NodeParams)


def _check_mode(mode: str) -> None:
    if mode not in ("angle", "hoist"):
        raise InputError(f"mode must be 'angle' or 'hoist', got {mode!r}")


def _check_coefficient(c: float) -> None:
    """A node's flow_resistance_coefficient: in (0, 1], or <= 0 for the plant's."""
    if not (math.isfinite(c) and c <= 1.0):
        raise InputError(f"flow_resistance_coefficient must be in (0, 1] (<= 0: the plant's), got {c!r}")


def _coefficient(c: float, plant_c: float) -> float:
    return c if c > 0.0 else plant_c


def _positive(params: NodeParams, name: str) -> None:
    value = getattr(params, name)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"{name} must be > 0, got {value!r}")


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return repr(value) if isinstance(value, float) else str(value)


def node_params(cls: type[P], values: dict[str, Any], node: str) -> P:
    """``cls`` from ``values`` (a node's parameters), type-checked and checked; ValueError in
    one line naming the node and the parameter."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known - set(ROS_PARAMETERS))
    if unknown:
        raise InputError(f"{node} has no parameter {', '.join(map(repr, unknown))} "
                         f"(it has: {', '.join(sorted(known))})")
    hints = get_type_hints(cls)
    typed: dict[str, Any] = {}
    for name in known & set(values):
        value, hint = values[name], hints[name]
        expected = hint if hint in (float, int, bool) else str
        if type(value) is not expected:  # as ROS: a double parameter does not take 5, only 5.0
            kind = {float: "a float (e.g. 5.0)", int: "an int", bool: "true or false",
                    str: "a string"}[expected]
            raise InputError(f"{node}: {name} must be {kind}, got {value!r}")
        typed[name] = value
    params = cls(**typed)
    try:
        params.check()
    except ValueError as exc:
        raise InputError(f"{node}: {exc}") from None
    return params


def twin_params_from_dict(tree: dict[str, Any], where: str = "params") -> TwinParams:
    nodes = {f.name: f for f in fields(TwinParams)}
    values: dict[str, Any] = {}
    for node, section in tree.items():
        if node not in nodes:
            raise InputError(f"{where}: no twin node {node!r} (nodes: {', '.join(nodes)})")
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise InputError(f"{where}: {node} must hold a 'ros__parameters:' mapping")
        try:
            values[node] = node_params(type(getattr(TwinParams(), node)), section["ros__parameters"], node)
        except ValueError as exc:
            raise InputError(f"{where}: {exc}") from None
    params = TwinParams(**values)
    for (follower, name), leader in FOLLOWS.items():
        value = getattr(getattr(params, leader), name)
        if name not in tree.get(follower, {}).get("ros__parameters", {}):
            params = dataclasses.replace(params, **{follower: dataclasses.replace(getattr(params, follower),
                                                                                  **{name: value})})
        elif getattr(getattr(params, follower), name) != value:
            raise InputError(f"{where}: {follower}'s {name} ({getattr(getattr(params, follower), name)}) "
                             f"must be {leader}'s ({value}): it runs by the same rule")
    return params


def load_twin_params(path: Path, what: str = "node parameter file") -> TwinParams:
    """The parameters in ``path``; errors name it and ``what`` it is."""
    return twin_params_from_dict(yaml_mapping(path, what), f"{path} ({what})")
