"""flow_node: pouring flow (Eq. 11-15) -> twin/pour.

``mode: angle`` drives the flow with measured tilts (``crane/ladle_angle``, e.g.
video every 2 s, as the paper validated); ``mode: hoist`` with the crane model's
tilt (joint 1 + joint 2 of ``twin/joint_states``). The charge is weighed from
``crane/load_cells`` (median of the first 5 s) unless ``initial_hm_mass`` > 0.
In angle mode each sample closes the interval from the previous one, so the
output trails the newest sample by one sampling period (and equals the offline
pipeline's).

With a charge history (``history``), a charge of a ladle the plant's ladle tracking named by its
weighing (``crane/ladle_id``) pours at the ladle's own c (core.ladles.charge_c): from the history
as it was at the start, and (``learn_ladle_c``) the twin's own finished charges (``twin/charges``).
"""

from __future__ import annotations

import time

from ladle_twin_msgs.msg import ChargeSummary, FlowEstimate, LadleAngle, LoadCells, PourState
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.charge_flow import ChargeFlow, FlowSettings, PourOutput
from ladle_twin_ros.core.input_wait import InputWait
from ladle_twin_ros.core.kinematics import tilt_angle
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import (
    CHECKPOINT_PERIOD,
    LATEST_QOS,
    OK,
    SHIFT_QOS,
    STREAM_QOS,
    TWIN_QOS,
    WARN,
    TwinNode,
    run_node,
    to_stamp,
)
from ladle_twin_ros.params import FlowParams
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    CHARGES_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    FLOW_NODE,
    JOINT_STATES_TOPIC,
    POUR_TOPIC,
    pour_state_fields,
)


class FlowNode(TwinNode[FlowParams]):
    def __init__(self) -> None:
        super().__init__(FLOW_NODE, FlowParams)
        self.mode = self.params.mode
        without = "every charge pours at the configured c"
        known, self.history_error = self.known_ladles(self.params.history, without)
        settings = FlowSettings(self.mode, self.params.coefficient(self.plant.flow_resistance_coefficient),
                                self.params.integration_step, self.params.publish_every,
                                self.params.initial_hm_mass, self.params.weigh_window, known)
        self.flow = ChargeFlow(self.plant, settings)  # the crane's day, charge by charge
        self.follow_ladle_id(self.flow.add_identity)
        if self.params.history and self.params.learn_ladle_c:
            self.create_subscription(ChargeSummary, CHARGES_TOPIC, self.on_charge, SHIFT_QOS)
        self.cells_hold = InputWait(self.params.cells_wait)  # the newest tilt held for the load cells
        self.create_timer(self.cells_hold.check_period, self._cells_late, clock=self.wall_clock)
        self.pub = self.writer(POUR_TOPIC)
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        if self.mode == "angle":
            self.create_subscription(LadleAngle, ANGLE_TOPIC, self.on_angle, STREAM_QOS)
            self.expect_input(ANGLE_TOPIC)
        else:
            # Transient-local, so the crane's first joint states are not lost while discovery
            # is still matching; kept ones from before the charge was weighed are skipped.
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joints, TWIN_QOS)
            self.expect_input(JOINT_STATES_TOPIC)
        if self.params.adapt_c:
            # the newest estimate of this charge's c, while it pours (estimator_node, --adapt-c)
            self.create_subscription(FlowEstimate, FLOW_ESTIMATE_TOPIC, self.on_estimate, LATEST_QOS)
        self.joint_names = (self.plant.joints[0].name, self.plant.joints[1].name)
        saved = self.checkpoints.load()
        if saved is not None:
            try:
                self.get_logger().warning(self.flow.resume(saved))
            except (KeyError, TypeError, ValueError) as exc:
                self.get_logger().error(f"checkpoint {self.checkpoints.path} unusable ({exc}): "
                                        "starting clean")

    def on_charge(self, msg: ChargeSummary) -> None:
        """The twin's own finished charge: its ladle's next charges' c (complete ones, as stored)."""
        if msg.ladle_id and not (msg.incomplete or msg.joined_mid_charge):
            self.flow.learn(msg.ladle_id, stamp_seconds(msg.end), msg.optimum_flow_resistance_coefficient)

    def on_cells(self, msg: LoadCells) -> None:
        self.heard(CELLS_TOPIC)
        self.cells_hold.heard(time.monotonic())
        self._out(self.flow.add_cells(stamp_seconds(msg.header.stamp), msg.main_hoist_kg, msg.aux_hoist_kg))

    def on_estimate(self, msg: FlowEstimate) -> None:
        self.flow.set_estimate(msg.charge_id, msg.pouring, msg.flow_resistance_coefficient)

    def on_angle(self, msg: LadleAngle) -> None:
        self.got_input(ANGLE_TOPIC)
        self._out(self.flow.add_tilt(stamp_seconds(msg.header.stamp), msg.angle))

    def on_joints(self, msg: JointState) -> None:
        self.got_input(JOINT_STATES_TOPIC)
        try:
            tilt = tilt_angle(dict(zip(msg.name, msg.position, strict=False)), self.plant)
        except KeyError:
            self.reject("missing_joint", f"joint_states lacks {self.joint_names}")
            return
        self._out(self.flow.add_tilt(stamp_seconds(msg.header.stamp), tilt))

    def _cells_late(self) -> None:
        """Load cells lost (a PLC outage, a restarted reader: none for cells_wait): integrate the
        newest tilt held for them. Load cells that come but trail the tilts (a loaded machine)
        are waited for: a tilt past a new ladle's hook is the next charge's, and only they tell."""
        if self.flow.waiting is not None and self.cells_hold.late(time.monotonic()):
            self._out(self.flow.drain(wait_for_cells=False))

    def _out(self, outputs: list[PourOutput]) -> None:
        """Publish what the rules gave, report what they refused, save the charge when due."""
        for output in outputs:
            self.publish(output)
        self.report(self.flow)
        # saved after what was integrated (a call with nothing new must not use up the period)
        if self.flow.integrated and self.checkpoint_due(CHECKPOINT_PERIOD):
            self.flow.integrated = False
            saved = self.flow.checkpoint()
            if saved is not None:
                self.checkpoints.save(saved)

    def publish(self, out: PourOutput) -> None:
        s = out.state
        msg = PourState()
        to_stamp(s.time, msg.header.stamp)
        msg.header.frame_id = "ladle"
        msg.charge_id = out.charge_id
        msg.resumed = out.resumed
        msg.joined_mid_charge = out.joined
        for name, value in pour_state_fields(s, out.initial_hm_mass, out.c, self.plant.hm_density).items():
            setattr(msg, name, value)
        self.pub.publish(msg)

    def health(self) -> tuple[int, str, dict[str, str]]:
        flow = self.flow
        if flow.tracker.current is None and flow.charge_id:
            level, message, values = super().health()
            values["charge_id"] = str(flow.charge_id)
            done = f"charge {flow.charge_id} done; no ladle on the hooks"
            return level, message if level != OK else done, values
        if self.history_error:
            return WARN, f"the ladles' own c not known: {self.history_error}", {}
        if flow.initial is None:
            return WARN, "waiting to weigh the charge from the load cells", {}
        level, message, values = super().health()
        values["initial_hm_mass_kg"] = f"{flow.initial:.0f}"
        values["charge_id"] = str(flow.charge_id)
        values["c"], values["c_source"] = f"{flow.c:.4f}", flow.c_source
        values["mode"] = self.mode
        values["tilts_before_weighing"] = str(flow.skipped_before_weighing)
        if flow.resumed_at is not None:
            values["resumed_from_checkpoint_at"] = f"{flow.resumed_at:.3f}"
            if level == OK:
                level, message = WARN, f"restarted mid-pour, resumed from t = {flow.resumed_at:.1f} s"
        return level, message, values


def main() -> int:
    return run_node(FlowNode)


if __name__ == "__main__":
    raise SystemExit(main())
