"""crane_model_node: steps the PyBullet crane on the hoist commands; publishes twin/joint_states.

Subscribes ``crane/hoist_cmd`` (held between updates), ``twin/friction`` (the
Coulomb/Stribeck terms for Eq. 1), ``twin/pour`` (HM left -> ladle mass) and
``crane/load_cells`` (each new ladle gets a fresh crane from its hook on). The rules (commands
applied at their stamps, held for the load cells, a fresh crane per ladle, clock jumps, in hoist
mode each state's answers from the flow and the friction estimator) are
:class:`~ladle_twin_ros.core.shadow_crane.ShadowCrane`'s; this node wires them to the topics,
publishes the states it returns with the crane's link poses, and reports its health. A timer
(or, under ``use_sim_time``, ``/clock``) moves the model on to the clock less
``command_latency``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from ladle_twin_msgs.msg import HoistCommand, JointFriction, LoadCells, PourState
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from ladle_twin_ros.core.crane_model import DriveCommand
from ladle_twin_ros.core.crane_urdf import HM_SURFACE, crane_urdf, hm_surface_transform
from ladle_twin_ros.core.friction import FrictionTerms
from ladle_twin_ros.core.link_poses import (
    IDENTITY,
    Transform,
    fixed_transforms,
    moving_transforms,
    urdf_joints,
)
from ladle_twin_ros.core.shadow_crane import ModelSample, ShadowCrane
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import (
    ERROR,
    LATEST_QOS,
    OK,
    STREAM_QOS,
    WARN,
    TwinNode,
    run_node,
    to_stamp,
)
from ladle_twin_ros.params import CraneModelParams
from ladle_twin_ros.topics import (
    CELLS_TOPIC,
    CLOCK_TOPIC,
    CRANE_MODEL_NODE,
    FRICTION_TOPIC,
    HOIST_TOPIC,
    JOINT_STATES_TOPIC,
    POUR_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    WORLD_FRAME,
)


class CraneModelNode(TwinNode[CraneModelParams]):
    def __init__(self) -> None:
        super().__init__(CRANE_MODEL_NODE, CraneModelParams)
        # The PyBullet state (rope lengths, joint angles, drive targets) is not kept across a
        # restart: a crane model restarted mid-run starts upright and says so, as an ERROR
        saved = self.checkpoints.load()
        lost_state_at = float(saved["time"]) if saved and "time" in saved else None
        hoist = self.params.mode == "hoist"
        p = self.params
        self.crane = ShadowCrane(self.plant, p.time_step, p.publish_period, p.cells_wait, lost_state_at,
                                 hoist=hoist, weigh_window=p.weigh_window)
        if lost_state_at is not None:
            self.get_logger().error(f"restarted mid-run: the crane's state at t = {lost_state_at:.2f} s "
                                    "is lost; the model starts over upright (hoist-mode results from here "
                                    "are not valid)")
        self.pub = self.writer(JOINT_STATES_TOPIC)
        # the crane drawn from its URDF (a viewer's 3D panel, RViz): its links' poses with every
        # joint state, from the same joint positions
        self.prefix = self.params.frame_prefix
        urdf = crane_urdf(self.plant, display=True, frame_prefix=self.prefix)
        self.urdf_joints = urdf_joints(urdf)
        self.tf_pub = self.writer(TF_TOPIC, TFMessage)
        self.description_pub = self.writer(ROBOT_DESCRIPTION_TOPIC, String)
        self.description_pub.publish(String(data=urdf))
        bridge_at = (0.0, self.params.runway_position, 0.0)
        root = Transform(WORLD_FRAME, self.prefix + self.crane.model.urdf_root, bridge_at, IDENTITY)
        static = [_transform(t, Time()) for t in (root, *fixed_transforms(self.urdf_joints))]
        self.static_pub = self.writer(TF_STATIC_TOPIC, TFMessage)
        self.static_pub.publish(TFMessage(transforms=static))  # stamp 0: valid at any time
        self.create_timer(self.crane.cells_hold.check_period, self._late, clock=self.wall_clock)
        # before the commands': a load cell sample and the commands of the same moment are taken
        # cell first, so a new ladle's crane starts at its hook, not at a command after it
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        self.create_subscription(HoistCommand, HOIST_TOPIC, self.on_command, STREAM_QOS)
        # angle mode: only the newest friction terms and HM count (a backlog costs one callback,
        # not one each); hoist mode: each is the answer to one of the model's states
        answers_qos = STREAM_QOS if hoist else LATEST_QOS
        self.create_subscription(JointFriction, FRICTION_TOPIC, self.on_friction, answers_qos)
        self.create_subscription(PourState, POUR_TOPIC, self.on_pour, answers_qos)
        self.expect_input(HOIST_TOPIC)
        if self.get_parameter("use_sim_time").value:
            # /clock as a subscription created after the command subscription: the executor
            # then takes queued commands before the tick that would step past them (a sim-time
            # timer would run first, whatever was queued).
            self.create_subscription(Clock, CLOCK_TOPIC, self.on_clock, 10)
        else:
            self.create_timer(self.params.publish_period, self.on_timer)

    def on_command(self, msg: HoistCommand) -> None:
        t = self.receive(HOIST_TOPIC, msg.header.stamp)
        if t is None:
            return
        command = DriveCommand(msg.main_hoist_rpm, msg.aux_hoist_rpm, msg.main_trolley_speed,
                               msg.aux_trolley_speed)
        if command.is_finite:
            self.accept(HOIST_TOPIC, t)
        self._publish(self.crane.add_command(t, command, time.monotonic()))

    def on_cells(self, msg: LoadCells) -> None:
        self.heard(CELLS_TOPIC)
        self._publish(self.crane.add_cells(stamp_seconds(msg.header.stamp), msg.main_hoist_kg,
                                           msg.aux_hoist_kg, time.monotonic()))

    def _late(self) -> None:
        self._publish(self.crane.late(time.monotonic()))

    def on_friction(self, msg: JointFriction) -> None:
        try:
            terms = [FrictionTerms(msg.normal_force[i], msg.coulomb_torque[i], msg.stribeck_torque[i],
                                   msg.contact_angle_static[i], msg.contact_angle_dynamic[i],
                                   self.plant.joints[i].velocity_tolerance) for i in range(4)]
        except (IndexError, ValueError) as exc:
            self.reject("bad_friction_terms", str(exc))
            return
        t = stamp_seconds(msg.header.stamp)
        self._publish(self.crane.set_friction_terms(t, terms, time.monotonic()))

    def on_pour(self, msg: PourState) -> None:
        t = stamp_seconds(msg.header.stamp)
        self._publish(self.crane.add_pour(t, msg.remaining_mass, time.monotonic()))

    def on_timer(self) -> None:
        self._tick(self.get_clock().now().nanoseconds * 1e-9)

    def on_clock(self, msg: Clock) -> None:
        self._tick(stamp_seconds(msg.clock))

    def _tick(self, now: float) -> None:
        self._publish(self.crane.tick(now, self.params.command_latency, time.monotonic()))

    def _publish(self, samples: list[ModelSample]) -> None:
        self.report(self.crane)
        # poses for no viewer cost the lockstep time; asked only when there are states to publish
        viewed = bool(samples) and self.tf_pub.get_subscription_count() > 0
        for sample in samples:
            s = sample.state
            msg = JointState()
            to_stamp(sample.time, msg.header.stamp)
            msg.header.frame_id = self.prefix + "bridge"
            msg.name = list(s.joint_names)
            msg.position = list(s.position)
            msg.velocity = list(s.velocity)
            msg.effort = list(s.effort)
            self.pub.publish(msg)
            if viewed:
                positions = dict(zip(s.joint_names, s.position, strict=True))
                surface = Transform(self.prefix + "ladle", self.prefix + HM_SURFACE,
                                    *hm_surface_transform(self.plant, s.tilt, sample.free_surface_level))
                links = [*moving_transforms(self.urdf_joints, positions), surface]
                self.tf_pub.publish(TFMessage(transforms=[_transform(t, msg.header.stamp) for t in links]))
        model_at = self.crane.model_time
        if model_at is not None and self.checkpoint_due():
            self.checkpoints.save({"time": model_at})

    def health(self) -> tuple[int, str, dict[str, str]]:
        s = self.crane.model.state()
        lag, lost_at = self.crane.lag, self.crane.lost_state_at
        values = {"tilt_deg": f"{math.degrees(s.tilt):.3f}", "loop_error_mm": f"{s.loop_error * 1e3:.4f}",
                  "hm_mass_kg": f"{s.hm_mass:.0f}", "wall_per_model_second": f"{lag:.3f}"}
        if lost_at is not None:
            values["lost_state_at"] = f"{lost_at:.3f}"
            return ERROR, (f"restarted mid-run: state at t = {lost_at:.1f} s lost, "
                           "hoist-mode results not valid"), values
        if self.crane.answers_lost:
            values["answers_lost"] = ", ".join(sorted(self.crane.answers_lost))
            return WARN, (f"no answers of the {' and '.join(sorted(self.crane.answers_lost))}: hoist-mode "
                          "results not valid"), values
        if s.loop_error > 1e-3:
            return ERROR, f"loop closure error {s.loop_error * 1e3:.2f} mm", values
        if lag > 1.0:
            return WARN, "stepping slower than the clock (lagging)", values
        return OK, "running", values


def _transform(t: Transform, stamp: Any) -> TransformStamped:
    out = TransformStamped()
    out.header.stamp = stamp
    out.header.frame_id = t.parent
    out.child_frame_id = t.child
    tr, q = out.transform.translation, out.transform.rotation
    tr.x, tr.y, tr.z = t.translation
    q.x, q.y, q.z, q.w = t.rotation
    return out


def main() -> int:
    return run_node(CraneModelNode)


if __name__ == "__main__":
    raise SystemExit(main())
