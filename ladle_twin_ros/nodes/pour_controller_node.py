"""pour_controller_node: a target flow (crane/pour_target) held by the tilt -> crane/hoist_cmd.

Subscribes ``crane/pour_target`` (``PourTarget``: rate, total, enable), ``twin/pour`` (the
tilt, the HM held and the flow, the charge's weighed mass), ``twin/flow_estimate`` when the
estimator runs (its c and its filtered HM are used then: c identified while pouring) and
``diagnostics`` (a twin node saying ERROR is an alarm). Every ``tick_period`` the controller
(:class:`~ladle_twin_ros.core.pour_control.PourController`) asks for the next tilt; the aux
hoist and trolley commands that make it (the pin's kinematics,
:func:`~ladle_twin_ros.core.kinematics.commands_from_tilt`) go out on ``crane/hoist_cmd``.
Commands are sent only while it tilts the ladle (approach, pour, tilt back) and one zero
command when it stops, so a crane under manual control is not driven. On disable, a target
that is not a number, an alarm or the twin's pour state older than ``stale_after`` it tilts
back and says why on /diagnostics. A new charge (twin/pour's charge_id) starts a new pour.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from ladle_twin_msgs.msg import FlowEstimate, HoistCommand, PourState, PourTarget

from ladle_twin_ros.core.kinematics import aux_command_for_step
from ladle_twin_ros.core.pour_control import (
    MOVING,
    ChargePours,
    ControlOutput,
    ControlState,
    PourController,
    twin_reading,
)
from ladle_twin_ros.core.pour_control import PourTarget as Target
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import (
    ERROR,
    LATEST_QOS,
    STREAM_QOS,
    WARN,
    TwinNode,
    run_node,
    status_level,
    status_node,
    to_stamp,
)
from ladle_twin_ros.params import PourControllerParams
from ladle_twin_ros.topics import (
    DIAGNOSTICS_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    HOIST_TOPIC,
    POUR_CONTROLLER_NODE,
    POUR_TARGET_TOPIC,
    POUR_TOPIC,
    TWIN_NODES,
)


class PourControllerNode(TwinNode[PourControllerParams]):
    def __init__(self) -> None:
        super().__init__(POUR_CONTROLLER_NODE, PourControllerParams)
        self.c_default = self.params.coefficient(self.plant.flow_resistance_coefficient)
        self.pub = self.writer(HOIST_TOPIC)
        self.create_subscription(PourTarget, POUR_TARGET_TOPIC, self.on_target, STREAM_QOS)
        self.create_subscription(PourState, POUR_TOPIC, self.on_pour, LATEST_QOS)
        self.create_subscription(FlowEstimate, FLOW_ESTIMATE_TOPIC, self.on_estimate, LATEST_QOS)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self.on_diagnostics, 50)
        self.expect_input(POUR_TOPIC)
        self.target: Target | None = None
        self.pour: PourState | None = None
        self.pour_heard = -math.inf  # wall time of the last twin/pour
        self.estimate: FlowEstimate | None = None
        self.errors: dict[str, str] = {}  # twin node -> its ERROR message
        plant, c, settings, tick = self.plant, self.c_default, self.params.settings(), self.params.tick_period
        self.pours = ChargePours(lambda initial: PourController(plant, initial, c, settings, tick))
        self.last: ControlOutput | None = None
        self.last_end = ""  # how the last pour ended ("aborted: disabled")
        self.create_timer(self.params.tick_period, self.tick)

    def on_target(self, msg: PourTarget) -> None:
        self.got_input(POUR_TARGET_TOPIC)
        self.target = Target(float(msg.rate), float(msg.total), bool(msg.enable))

    def on_pour(self, msg: PourState) -> None:
        t = self.receive(POUR_TOPIC, msg.header.stamp)
        if t is None:
            return
        self.accept(POUR_TOPIC, t)
        self.pour, self.pour_heard = msg, time.monotonic()
        self.pours.charge_seen(msg.charge_id, msg.initial_mass)

    def on_estimate(self, msg: FlowEstimate) -> None:
        self.heard(FLOW_ESTIMATE_TOPIC)
        self.estimate = msg if msg.charge_id == self.pours.charge_id else None

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status_node(status)
            if node in TWIN_NODES:
                level = status_level(status)
                if level == ERROR:
                    self.errors[node] = status.message
                else:
                    self.errors.pop(node, None)

    def tick(self) -> None:
        controller, pour, est = self.pours.controller, self.pour, self.estimate
        if controller is None or pour is None:
            return
        now = stamp_seconds(self.get_clock().now().to_msg())
        reading = twin_reading(now, time.monotonic() - self.pour_heard, stamp_seconds(pour.header.stamp),
                               pour.remaining_mass, self.c_default,
                               None if est is None else (stamp_seconds(est.header.stamp), est.remaining_mass,
                                                         est.flow_resistance_coefficient))
        alarm = "; ".join(f"{n} ERROR ({m})" for n, m in sorted(self.errors.items()))
        before = controller.state
        out = controller.step(now, pour.tilt_angle, reading.tilt_time, reading.hm_mass, reading.hm_time,
                              reading.c, self.target, measured_rate=pour.mass_flow_rate, alarm=alarm)
        self.last = out
        if out.state in MOVING:
            self.send(now, out.base, out.tilt)
        elif before in MOVING:
            self.send(now, out.tilt, out.tilt)  # stopped: the drives still
        if out.state != before and out.reason:
            said = f"pour {self.pours.charge_id}: {out.state.value} ({out.reason})"
            if out.state == ControlState.ABORTED:  # rclpy: one severity per call site
                self.get_logger().warning(said)
            else:
                self.get_logger().info(said)
        if out.state in (ControlState.DONE, ControlState.ABORTED):
            self.last_end = f"{out.state.value}: {out.reason}"
        self.pours.stepped(out)

    def send(self, now: float, start: float, goal: float) -> None:
        msg = HoistCommand()
        to_stamp(now, msg.header.stamp)
        msg.header.frame_id = "crane"
        msg.main_hoist_rpm, msg.main_trolley_speed = 0.0, 0.0
        dt = self.params.tick_period
        msg.aux_hoist_rpm, msg.aux_trolley_speed = aux_command_for_step(now, start, goal, dt, self.plant)
        self.pub.publish(msg)

    def health(self) -> tuple[int, str, dict[str, str]]:
        level, _, values = super().health()
        out = self.last
        if out is None:
            return level, "waiting for a weighed charge (twin/pour)", values
        values.update({"state": out.state.value, "charge_id": str(self.pours.charge_id),
                       "rate_asked": f"{out.rate:.1f}", "poured": f"{out.poured:.1f}",
                       "reference": f"{out.reference:.1f}", "reason": out.reason, "last_end": self.last_end})
        if out.state == ControlState.ABORTED or (out.state == ControlState.STOPPING and
                                                 not out.reason.startswith("the total")):
            return max(level, WARN), f"{out.state.value}: {out.reason}", values
        return level, out.state.value, values


def main() -> int:
    return run_node(PourControllerNode)


if __name__ == "__main__":
    raise SystemExit(main())
