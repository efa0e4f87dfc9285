"""hmi_server_node: the twin's outputs as an OPC UA server for plant HMI/SCADA.

Subscribes ``twin/pour``, ``twin/weight_comparison``, ``twin/charges``, ``twin/friction``,
``twin/flow_estimate``, ``crane/load_cells`` and ``diagnostics`` of each crane of its config
(the twin nodes of this namespace for ``crane:``; of each crane's namespace for ``cranes:``)
and keeps that crane's object of :mod:`ladle_twin_ros.opcua.hmi_server` up to date, each
value stamped (SourceTimestamp) with its message's stamp. ChargeState follows the
ladle with the lifecycle's own tracker (load cells and the twin's tilt). Alarm flags use
:class:`~ladle_twin_ros.core.alarms.HeldLimit` on the messages' time. The
server (asyncua) runs on its own asyncio thread; the config (``hmi_config``,
example config/hmi_reference.yaml) sets endpoint, security and limits.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from ladle_twin_msgs.msg import (
    ChargeSummary,
    FlowEstimate,
    JointFriction,
    LoadCells,
    PourState,
    WeightComparison,
)

from ladle_twin_ros.core.alarms import HeldLimit
from ladle_twin_ros.core.charges import ChargeTracker
from ladle_twin_ros.core.comparison import measured_hm_mass
from ladle_twin_ros.core.ladle_geometry import charge_capacity
from ladle_twin_ros.io.bag import stamp_seconds
from ladle_twin_ros.nodes.common import (
    ERROR,
    OK,
    SHIFT_QOS,
    STALE,
    STREAM_QOS,
    TwinNode,
    run_node,
    status_level,
    status_node,
)
from ladle_twin_ros.opcua.hmi_server import (
    HEALTH_NODES,
    HmiCrane,
    HmiServer,
    estimate_values,
    hmi_variables,
    load_hmi_config,
)
from ladle_twin_ros.opcua.loop_thread import LoopThread
from ladle_twin_ros.params import HmiServerParams
from ladle_twin_ros.resources import config_path
from ladle_twin_ros.topics import (
    CELLS_TOPIC,
    CHARGES_TOPIC,
    COMPARISON_TOPIC,
    DIAGNOSTICS_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    FRICTION_TOPIC,
    HMI_SERVER_NODE,
    POUR_TOPIC,
    resolve_topic,
)

DIAGNOSTICS_SILENT = 5.0  # s of wall time without a node's diagnostics -> its Health says STALE


class CraneFeed:
    """One crane object of the server, kept up to date from the twin graph in its namespace: the
    crane's own alarms, charge tracker and node health (nothing is shared between cranes)."""

    def __init__(self, node: HmiServerNode, crane: HmiCrane) -> None:
        self.node, self.name = node, crane.name
        plant, limits = node.plant, node.config.limits
        self.pour_rate_alarm = HeldLimit(limits.max_pour_rate, limits.hold_time)
        self.error_alarm = HeldLimit(limits.max_weight_error_percent, limits.hold_time)
        self.node_levels: dict[str, int] = {}
        self.node_heard: dict[str, float] = {}
        self.last_output: float | None = None
        self.tracker = ChargeTracker(plant.ladle.empty_mass, charge_capacity(plant), plant.charge_limits)
        self.charge_state = ""
        self.finished: set[tuple[int, int, int]] = set()  # (charge_id, start) of each summary heard

        def topic(name: str) -> str:  # the node's own namespace (relative) or the crane's
            return resolve_topic(name, crane.namespace) if crane.namespace else name
        self.pour_topic, self.comparison_topic = topic(POUR_TOPIC), topic(COMPARISON_TOPIC)
        for name, typ, callback, qos in (
                (POUR_TOPIC, PourState, self.on_pour, STREAM_QOS),
                (COMPARISON_TOPIC, WeightComparison, self.on_comparison, STREAM_QOS),
                (CHARGES_TOPIC, ChargeSummary, self.on_charge, SHIFT_QOS),
                (FRICTION_TOPIC, JointFriction, self.on_friction, STREAM_QOS),
                (FLOW_ESTIMATE_TOPIC, FlowEstimate, self.on_estimate, STREAM_QOS),
                (CELLS_TOPIC, LoadCells, self.on_cells, STREAM_QOS),
                (DIAGNOSTICS_TOPIC, DiagnosticArray, self.on_diagnostics, 50)):
            node.create_subscription(typ, topic(name), callback, qos)
        node.expect_input(self.pour_topic)

    def _write(self, values: dict[str, Any], stamp: float | None) -> None:
        self.node.write(self.name, values, stamp)

    def _twin_output(self, topic: str, stamp: Any, kind: str, values: dict[str, float]) -> float | None:
        """A twin output arrived: its stamp in s, or None (counted) when it goes backwards or
        holds a non-finite value."""
        t = self.node.receive(topic, stamp)
        if t is None or not self.node.finite(kind, values):
            return None
        self.node.accept(topic, t)
        self.last_output = time.monotonic()
        return t

    def on_pour(self, msg: PourState) -> None:
        values = {"TiltAngle": math.degrees(msg.tilt_angle), "PourRate": msg.mass_flow_rate,
                  "PouredMass": msg.poured_mass, "RemainingMass": msg.remaining_mass,
                  "InitialMass": msg.initial_mass}
        t = self._twin_output(self.pour_topic, msg.header.stamp, "bad_pour_state", values)
        if t is None:
            return
        self.pour_rate_alarm.update(t, msg.mass_flow_rate)
        self.tracker.add_tilt(t, msg.tilt_angle)
        self._write({**values, "Pouring": bool(msg.pouring), "ChargeId": msg.charge_id,
                     **self._charge_state(), **self.alarm_values()}, t)

    def on_comparison(self, msg: WeightComparison) -> None:
        values = {"MeasuredHmMass": msg.measured_hm_mass, "SimulatedHmMass": msg.simulated_hm_mass,
                  "WeightError": msg.error_percent}
        t = self._twin_output(self.comparison_topic, msg.header.stamp, "bad_weight_comparison", values)
        if t is None:
            return
        self.error_alarm.update(t, msg.error_percent)
        # the means are NaN until the pour has started: passed on as NaN ("no value yet")
        means = {"MeanWeightError": msg.mean_error_percent,
                 "MeanWeightErrorFirst75": msg.mean_error_percent_first75}
        self._write({**values, **means, **self.alarm_values()}, t)

    def _charge_state(self) -> dict[str, str]:
        """ChargeState when it changed (clients are notified of changes only)."""
        state = self.tracker.phase.value
        if state == self.charge_state:
            return {}
        self.charge_state = state
        return {"ChargeState": state}

    def on_charge(self, msg: ChargeSummary) -> None:
        """A finished charge (kept by twin/charges: a restarted HMI hears the shift again)."""
        self.finished.add((msg.charge_id, msg.start.sec, msg.start.nanosec))
        self._write({"ChargeCount": len(self.finished), "LastCharge/ChargeId": msg.charge_id,
                     "LastCharge/InitialMass": msg.initial_mass, "LastCharge/PouredMass": msg.poured_mass,
                     "LastCharge/MeanWeightError": msg.mean_error_percent,
                     "LastCharge/MeanWeightErrorFirst75": msg.mean_error_percent_first75,
                     "LastCharge/OptimumC": msg.optimum_flow_resistance_coefficient,
                     "LastCharge/Incomplete": bool(msg.incomplete)}, stamp_seconds(msg.header.stamp))

    def on_estimate(self, msg: FlowEstimate) -> None:
        """estimator_node's estimate (with --estimate-c); time_to_empty may be inf ("never")."""
        values = estimate_values(msg.flow_resistance_coefficient, msg.flow_resistance_coefficient_sigma,
                                 msg.tilt_offset, msg.poured_fraction, msg.remaining_mass_in_10s,
                                 msg.remaining_mass_in_30s, msg.time_to_empty,
                                 msg.final_poured_mass_if_stopped)
        checked = {k: v for k, v in values.items() if k != "Estimate/TimeToEmpty"}
        if self.node.finite("bad_flow_estimate", checked):
            self._write(values, stamp_seconds(msg.header.stamp))

    def on_friction(self, msg: JointFriction) -> None:
        values = {f"Friction/{name}Torque": torque for name, torque in zip(msg.joint_names, msg.torque,
                                                                           strict=False)
                  if f"Friction/{name}Torque" in self.node.server.variables}
        if self.node.finite("bad_friction", values):
            self._write(values, stamp_seconds(msg.header.stamp))

    def on_cells(self, msg: LoadCells) -> None:
        values = {"MainHoistLoad": msg.main_hoist_kg, "AuxHoistLoad": msg.aux_hoist_kg}
        if self.node.finite("non_finite_load_cells", values):
            t = stamp_seconds(msg.header.stamp)
            self.tracker.add_cells(t, measured_hm_mass(msg.main_hoist_kg, msg.aux_hoist_kg, self.node.plant))
            self._write({**values, **self._charge_state()}, t)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        values: dict[str, Any] = {}
        for status in msg.status:
            node = status_node(status)
            if node not in HEALTH_NODES:
                continue
            level = status_level(status)
            self.node_levels[node] = level
            self.node_heard[node] = time.monotonic()
            values[f"Health/{node}Level"] = level
            values[f"Health/{node}Message"] = status.message
        if values:
            self._write({**values, **self.alarm_values()}, None)

    def check_stale(self) -> None:
        now = time.monotonic()
        values: dict[str, Any] = {}
        for node, heard in self.node_heard.items():
            if now - heard > DIAGNOSTICS_SILENT and self.node_levels.get(node) != STALE:
                self.node_levels[node] = STALE
                values[f"Health/{node}Level"] = STALE
                values[f"Health/{node}Message"] = f"no diagnostics for {now - heard:.0f} s"
        # every second, so InputsStale rises even when nothing else arrives (clients are only
        # notified of changes)
        self._write({**values, **self.alarm_values()}, None)

    def alarm_values(self) -> dict[str, bool]:
        now = time.monotonic()
        stale_after = self.node.config.limits.stale_after
        stale_output = self.last_output is None or now - self.last_output > stale_after
        return {
            "Alarms/PourRateHigh": self.pour_rate_alarm.active,
            "Alarms/WeightErrorHigh": self.error_alarm.active,
            "Alarms/InputsStale": stale_output or STALE in self.node_levels.values(),
            "Alarms/TwinFault": ERROR in self.node_levels.values(),
        }


class HmiServerNode(TwinNode[HmiServerParams]):
    def __init__(self) -> None:
        super().__init__(HMI_SERVER_NODE, HmiServerParams)
        path = self.params.hmi_config or str(config_path("hmi_reference.yaml"))
        self.config = load_hmi_config(Path(path))
        self.server = HmiServer(self.config, hmi_variables(self.plant, self.config.limits))
        self.writes = 0
        self._opcua = LoopThread("opcua-server")
        try:
            self._opcua.start(self.server.start)
        except Exception as exc:
            self._opcua.stop()
            raise RuntimeError(f"HMI OPC UA server did not start on {self.config.endpoint}: {exc}") from exc
        cranes = ", ".join(f"{c.name} ({c.namespace or self.get_namespace()})" for c in self.config.cranes)
        self.get_logger().info(f"HMI OPC UA server on {self.config.endpoint} for {cranes} "
                               f"(policies {', '.join(self.config.security.policies)}, anonymous "
                               f"{'allowed' if self.config.security.allow_anonymous else 'refused'})")
        self.feeds = [CraneFeed(self, crane) for crane in self.config.cranes]
        self.create_timer(1.0, self.check_stale)

    def write(self, crane: str, values: dict[str, Any], stamp: float | None) -> None:
        """Hand a crane's values to the server thread (never blocks the ROS thread)."""
        self.writes += 1
        self._opcua.submit(self.server.write(values, stamp, crane))

    def finite(self, kind: str, values: dict[str, float]) -> bool:
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if bad:
            self.reject(kind, f"non-finite {', '.join(bad)}")
        return not bad

    def check_stale(self) -> None:
        for feed in self.feeds:
            feed.check_stale()

    def health(self) -> tuple[int, str, dict[str, str]]:
        values = {"endpoint": self.config.endpoint, "writes": str(self.writes)}
        for feed in self.feeds:
            prefix = f"{feed.name}." if len(self.feeds) > 1 else ""
            values.update({prefix + k.partition("/")[2]: str(v) for k, v in feed.alarm_values().items()})
        return OK, "serving", values

    def destroy_node(self) -> None:
        self._opcua.stop(self.server.stop)
        super().destroy_node()


def main() -> int:
    return run_node(HmiServerNode)


if __name__ == "__main__":
    raise SystemExit(main())
