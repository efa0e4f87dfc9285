"""hmi_server_node: the twin's outputs as an OPC UA server for plant HMI/SCADA.

Subscribes ``twin/pour``, ``twin/weight_comparison``, ``twin/charges``, ``twin/friction``,
``twin/flow_estimate``, ``crane/load_cells`` and ``diagnostics`` of each crane of its config
(the twin nodes of this namespace for ``crane:``; of each crane's namespace for ``cranes:``)
and keeps that crane's object of :mod:`ladle_twin_ros.opcua.hmi_server` up to date, each
value stamped (SourceTimestamp) with its message's stamp. What each crane's object shows (alarm
flags, ChargeState, the count of finished charges, node health and staleness) is
:class:`~ladle_twin_ros.core.hmi_view.CraneView`'s. The server (asyncua) runs on its own
asyncio thread; the config (``hmi_config``, example config/hmi_reference.yaml) sets endpoint,
security and limits.
"""

from __future__ import annotations

import errno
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

from ladle_twin_ros.core.hmi_view import CraneView
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes import NodeConfigError
from ladle_twin_ros.nodes.common import (
    OK,
    SHIFT_QOS,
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
    ladle_variables,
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


class CraneFeed:
    """One crane object of the server, kept up to date from the twin graph in its namespace."""

    def __init__(self, node: HmiServerNode, crane: HmiCrane) -> None:
        self.node, self.name = node, crane.name
        self.view = CraneView(node.plant, node.config.limits)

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
        return t

    def on_pour(self, msg: PourState) -> None:
        values = {"tilt": msg.tilt_angle, "rate": msg.mass_flow_rate, "poured": msg.poured_mass,
                  "remaining": msg.remaining_mass, "initial": msg.initial_mass}
        t = self._twin_output(self.pour_topic, msg.header.stamp, "bad_pour_state", values)
        if t is not None:
            self._write(self.view.pour(t, **values, pouring=bool(msg.pouring), charge_id=msg.charge_id,
                                       wall=time.monotonic()), t)

    def on_comparison(self, msg: WeightComparison) -> None:
        values = {"measured": msg.measured_hm_mass, "simulated": msg.simulated_hm_mass,
                  "error_percent": msg.error_percent}
        t = self._twin_output(self.comparison_topic, msg.header.stamp, "bad_weight_comparison", values)
        if t is not None:
            self._write(self.view.comparison(t, **values, mean_percent=msg.mean_error_percent,
                                             mean_first75_percent=msg.mean_error_percent_first75,
                                             wall=time.monotonic()), t)

    def show_ladles(self, known: dict[str, list[tuple[float, float]]]) -> None:
        """The charge history's ladles (their end stamps and optimum c)."""
        self._write(self.view.known_ladles(known), None)

    def on_charge(self, msg: ChargeSummary) -> None:
        """A finished charge (kept by twin/charges: a restarted HMI hears the shift again)."""
        self._write(self.view.summary(msg.charge_id, stamp_seconds(msg.start), msg.initial_mass,
                                      msg.poured_mass, msg.mean_error_percent, msg.mean_error_percent_first75,
                                      msg.optimum_flow_resistance_coefficient, bool(msg.incomplete),
                                      bool(msg.joined_mid_charge), msg.ladle_id, msg.heat_id,
                                      stamp_seconds(msg.end)),
                    stamp_seconds(msg.header.stamp))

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
        if self.node.finite("non_finite_load_cells", {"MainHoistLoad": msg.main_hoist_kg,
                                                        "AuxHoistLoad": msg.aux_hoist_kg}):
            t = stamp_seconds(msg.header.stamp)
            self._write(self.view.cells(t, msg.main_hoist_kg, msg.aux_hoist_kg), t)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        statuses = [(status_node(s), status_level(s), s.message) for s in msg.status
                    if status_node(s) in HEALTH_NODES]
        values = self.view.health(statuses, time.monotonic())
        if values:
            self._write(values, None)

    def check_stale(self) -> None:
        self._write(self.view.check_stale(time.monotonic()), None)


class HmiServerNode(TwinNode[HmiServerParams]):
    def __init__(self) -> None:
        super().__init__(HMI_SERVER_NODE, HmiServerParams)
        path = self.params.hmi_config or str(config_path("hmi_reference.yaml"))
        self.config = load_hmi_config(Path(path))
        self.server = HmiServer(self.config, hmi_variables(self.plant, self.config.limits), ladle_variables())
        self.writes = 0
        self._opcua = LoopThread("opcua-server")
        try:
            self._opcua.start(self.server.start)
        except Exception as exc:
            self._opcua.stop()
            if isinstance(exc, OSError) and exc.errno == errno.EADDRINUSE:
                raise NodeConfigError(f"the HMI OPC UA server cannot listen on {self.config.endpoint}: the "
                                      f"port is in use (another server holds it: set another endpoint in "
                                      f"{path})") from None
            raise RuntimeError(f"HMI OPC UA server did not start on {self.config.endpoint}: {exc}") from exc
        cranes = ", ".join(f"{c.name} ({c.namespace or self.get_namespace()})" for c in self.config.cranes)
        self.get_logger().info(f"HMI OPC UA server on {self.config.endpoint} for {cranes} "
                               f"(policies {', '.join(self.config.security.policies)}, anonymous "
                               f"{'allowed' if self.config.security.allow_anonymous else 'refused'})")
        self.feeds = [CraneFeed(self, crane) for crane in self.config.cranes]
        known, _ = self.known_ladles(self.params.history, "the HMI shows this shift's ladles only")
        for feed in self.feeds:  # ladles move between cranes: each crane's object shows every one
            feed.show_ladles(known)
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
            alarms = feed.view.alarm_values(time.monotonic())
            values.update({prefix + k.partition("/")[2]: str(v) for k, v in alarms.items()})
        return OK, "serving", values

    def destroy_node(self) -> None:
        self._opcua.stop(self.server.stop)
        super().destroy_node()


def main() -> int:
    return run_node(HmiServerNode)


if __name__ == "__main__":
    raise SystemExit(main())
