"""flow_node: pouring flow (Eq. 11-15) -> twin/pour.

``mode: angle`` drives the flow with measured tilts (``crane/ladle_angle``, e.g.
video every 2 s, as the paper validated); ``mode: hoist`` with the crane model's
tilt (joint 1 + joint 2 of ``twin/joint_states``). The charge is weighed from
``crane/load_cells`` (median of the first 5 s) unless ``initial_hm_mass`` > 0.
In angle mode each sample closes the interval from the previous one, so the
output trails the newest sample by one sampling period (and equals the offline
pipeline's).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

from ladle_twin_msgs.msg import LadleAngle, LoadCells, PourState
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.comparison import ChargeWeigher, measured_hm_mass
from ladle_twin_ros.core.flow import AngleDrivenFlow, FlowCheckpoint, FlowState
from ladle_twin_ros.core.kinematics import tilt_angle
from ladle_twin_ros.core.ladle_geometry import charge_capacity, tables_for
from ladle_twin_ros.nodes.common import (
    OK,
    STREAM_QOS,
    TWIN_QOS,
    WARN,
    TwinNode,
    run_node,
    stamp_seconds,
    to_stamp,
)
from ladle_twin_ros.params import FlowParams
from ladle_twin_ros.topics import ANGLE_TOPIC, CELLS_TOPIC, JOINT_STATES_TOPIC, POUR_TOPIC, pour_state_fields

CHECKPOINT_PERIOD = 0.2  # s of wall time between saved states (a restart resumes from the last)


class FlowNode(TwinNode[FlowParams]):
    def __init__(self) -> None:
        super().__init__("flow_node", FlowParams)
        self.mode = self.params.mode
        self.c = self.params.coefficient(self.plant.flow_resistance_coefficient)
        self.dt = self.params.integration_step
        self.publish_every = self.params.publish_every
        initial = self.params.initial_hm_mass
        self.initial: float | None = initial if initial > 0 else None
        self.weigher = ChargeWeigher(self.params.weigh_window, charge_capacity(self.plant))
        self.flow: AngleDrivenFlow | None = None
        self.pending: list[tuple[float, float]] = []
        self.pub = self.create_publisher(PourState, POUR_TOPIC, TWIN_QOS)
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        if self.mode == "angle":
            self.create_subscription(LadleAngle, ANGLE_TOPIC, self.on_angle, STREAM_QOS)
            self.expect_input(ANGLE_TOPIC)
        else:
            # Transient-local, so the crane's first joint states are not lost while discovery
            # is still matching; kept ones from before the charge was weighed are skipped (_drain).
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joints, TWIN_QOS)
            self.expect_input(JOINT_STATES_TOPIC)
        self.joint_names = (self.plant.joints[0].name, self.plant.joints[1].name)
        self.count = 0
        self.skipped_before_weighing = 0
        self.resumed_at: float | None = None
        self._resume(self.checkpoints.load())

    def _new_flow(self) -> AngleDrivenFlow:
        assert self.initial is not None
        crane, lad = self.plant.crane, self.plant.ladle
        return AngleDrivenFlow(tables_for(self.plant), self.c, self.initial / self.plant.hm_density,
                               lad.lip_radius, self.plant.gravity, crane.min_tilt, crane.max_tilt, self.dt)

    def _resume(self, saved: dict[str, Any] | None) -> None:
        """A restart mid-pour goes on from the previous process's checkpoint: the same charge, the
        same poured mass; tilts older than it (the crane's kept joint states) are skipped."""
        if saved is None:
            return
        try:
            checkpoint = FlowCheckpoint(**saved["flow"])
            self.initial = float(saved["initial"])
            self.flow = self._new_flow()
            self.flow.resume(checkpoint)
        except (KeyError, TypeError, ValueError) as exc:
            self.initial, self.flow = None, None
            self.get_logger().error(f"checkpoint {self.checkpoints.path} unusable ({exc}): starting clean")
            return
        self.resumed_at = checkpoint.time
        self.get_logger().warning(
            f"restarted mid-pour: resumed from the checkpoint at t = {checkpoint.time:.2f} s "
            f"({checkpoint.poured_volume * self.plant.hm_density / 1e3:.1f} t of "
            f"{self.initial / 1e3:.1f} t poured); tilts missed while down are interpolated")

    def on_cells(self, msg: LoadCells) -> None:
        if self.initial is not None:
            return
        if not (math.isfinite(msg.main_hoist_kg) and math.isfinite(msg.aux_hoist_kg)):
            self.reject("non_finite_load_cells", "NaN/inf load cell value")
            return
        refused = len(self.weigher.refused)
        weighed = self.weigher.add(stamp_seconds(msg.header.stamp),
                                   measured_hm_mass(msg.main_hoist_kg, msg.aux_hoist_kg, self.plant))
        if len(self.weigher.refused) > refused:
            self.reject("implausible_charge", f"{self.weigher.refused[-1]}; weighing again from here")
        if weighed is None:
            return
        self.initial = weighed
        self.get_logger().info(f"charge weighed from the load cells: {weighed / 1e3:.1f} t")
        self._drain()

    def on_angle(self, msg: LadleAngle) -> None:
        self.got_input(ANGLE_TOPIC)
        self._tilt(stamp_seconds(msg.header.stamp), msg.angle)

    def on_joints(self, msg: JointState) -> None:
        self.got_input(JOINT_STATES_TOPIC)
        try:
            tilt = tilt_angle(dict(zip(msg.name, msg.position, strict=False)), self.plant)
        except KeyError:
            self.reject("missing_joint", f"joint_states lacks {self.joint_names}")
            return
        self._tilt(stamp_seconds(msg.header.stamp), tilt)

    def _tilt(self, t: float, tilt: float) -> None:
        self.pending.append((t, tilt))
        self._drain()

    def _drain(self) -> None:
        if self.initial is None:
            return
        if self.flow is None:
            self.flow = self._new_flow()
        # Hoist mode, weighing from the load cells: tilts from before the weighing started (a
        # restarted node gets the crane's kept history) must not be integrated against a charge
        # weighed after them; resumed, those up to the checkpoint are integrated already.
        since = self.weigher.start if self.mode == "hoist" and self.weigher.result is not None else None
        for t, tilt in self.pending:
            if since is not None and t < since:
                self.skipped_before_weighing += 1
                continue
            if self.resumed_at is not None and t <= self.resumed_at:
                continue
            states, reason = self.flow.add_sample(t, tilt)
            if reason:
                self.reject(reason, f"tilt sample t={t:.3f} s, {tilt!r} rad")
                continue
            for k, state in enumerate(states):
                self.count += 1
                # In angle mode each sample's last state goes out too: it is the newest the
                # twin knows (and what a lockstep player waits for).
                if self.count % self.publish_every == 0 or (self.mode == "angle" and k == len(states) - 1):
                    self.publish(state)
        self.pending.clear()
        if self.checkpoint_due(CHECKPOINT_PERIOD):
            checkpoint = self.flow.checkpoint()
            if checkpoint is not None:
                self.checkpoints.save({"initial": self.initial, "flow": asdict(checkpoint)})

    def publish(self, s: FlowState) -> None:
        assert self.initial is not None
        msg = PourState()
        to_stamp(s.time, msg.header.stamp)
        msg.header.frame_id = "ladle"
        for name, value in pour_state_fields(s, self.initial, self.c, self.plant.hm_density).items():
            setattr(msg, name, value)
        self.pub.publish(msg)

    def health(self) -> tuple[int, str, dict[str, str]]:
        if self.initial is None:
            return WARN, "waiting to weigh the charge from the load cells", {}
        level, message, values = super().health()
        values["initial_hm_mass_kg"] = f"{self.initial:.0f}"
        values["mode"] = self.mode
        values["tilts_before_weighing"] = str(self.skipped_before_weighing)
        if self.resumed_at is not None:
            values["resumed_from_checkpoint_at"] = f"{self.resumed_at:.3f}"
            if level == OK:
                level, message = WARN, f"restarted mid-pour, resumed from t = {self.resumed_at:.1f} s"
        return level, message, values


def main() -> int:
    return run_node(FlowNode)


if __name__ == "__main__":
    raise SystemExit(main())
