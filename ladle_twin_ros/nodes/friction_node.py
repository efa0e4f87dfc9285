"""friction_node: joint loads (Eq. 5-10) and Coulomb/Stribeck terms (Eq. 2-4) -> twin/friction.

Subscribes ``twin/joint_states`` (the tilt, joint velocities) and ``twin/pour`` (HM left);
the estimate is :class:`~ladle_twin_ros.core.friction.FrictionEstimator`'s; the crane model
evaluates Eq. 1 with the terms at every physics step. Angle mode: the slowly varying terms of
the newest tilt and HM every ``publish_period`` of node time. Hoist mode: each pour state
answered with the terms for its tilt and HM, stamped as the crane state it answers
(:class:`~ladle_twin_ros.core.friction.PourStateFriction`): the crane steps on with them.
"""

from __future__ import annotations

import math

from ladle_twin_msgs.msg import JointFriction, PourState
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.friction import (
    FrictionEstimator,
    PourStateFriction,
    StampedFriction,
    stamped_friction,
)
from ladle_twin_ros.core.kinematics import tilt_angle
from ladle_twin_ros.io.stamps import stamp_seconds
from ladle_twin_ros.nodes.common import LATEST_QOS, STREAM_QOS, TWIN_QOS, WARN, TwinNode, run_node, to_stamp
from ladle_twin_ros.params import FrictionParams
from ladle_twin_ros.topics import FRICTION_NODE, FRICTION_TOPIC, JOINT_STATES_TOPIC, POUR_TOPIC


class FrictionNode(TwinNode[FrictionParams]):
    def __init__(self) -> None:
        super().__init__(FRICTION_NODE, FrictionParams)
        self.estimator = FrictionEstimator(self.plant)
        self.names = [j.name for j in self.plant.joints]
        self.pub = self.writer(FRICTION_TOPIC)
        self.expect_input(JOINT_STATES_TOPIC)
        self.hm_mass = self.plant.hm_mass
        self.latest: JointState | None = None
        self.slack = False
        self.answers: PourStateFriction | None = None
        if self.params.mode == "hoist":
            # every state and every pour state: each pour is answered with its crane state's
            # velocities (transient-local: the crane's first states are not lost to discovery)
            self.answers = PourStateFriction(self.estimator)
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joints, TWIN_QOS)
            self.create_subscription(PourState, POUR_TOPIC, self.on_pour, STREAM_QOS)
        else:
            # Only the newest joint state and HM are used (at each publish): keep one, so a burst
            # of them (fast replay) costs one callback, not one each.
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joints, LATEST_QOS)
            self.create_subscription(PourState, POUR_TOPIC, self.on_pour, LATEST_QOS)
            self.create_timer(self.params.publish_period, self.publish)

    def on_joints(self, msg: JointState) -> None:
        t = self.receive(JOINT_STATES_TOPIC, msg.header.stamp)
        if t is None:
            return
        try:
            idx = [list(msg.name).index(n) for n in self.names]
            values = [msg.position[i] for i in idx] + [msg.velocity[i] for i in idx]
        except (ValueError, IndexError):
            self.reject("missing_joint", f"joint_states lacks a position or velocity of one of {self.names}")
            return
        if not all(math.isfinite(v) for v in values):
            self.reject("non_finite", "NaN/inf in joint_states")
            return
        self.accept(JOINT_STATES_TOPIC, t)
        self.latest = msg
        if self.answers is not None:
            self._send(self.answers.add_state(t, values[len(idx):]))

    def on_pour(self, msg: PourState) -> None:
        if not (math.isfinite(msg.remaining_mass) and msg.remaining_mass >= 0.0):
            self.reject("bad_pour_state", f"remaining_mass={msg.remaining_mass}")
            return
        self.hm_mass = msg.remaining_mass
        if self.answers is not None:
            t = stamp_seconds(msg.header.stamp)
            self._send(self.answers.add_pour(t, msg.tilt_angle, msg.remaining_mass))

    def publish(self) -> None:
        """Angle mode: the terms of the newest tilt and HM."""
        msg = self.latest
        if msg is None:
            return
        positions = dict(zip(msg.name, msg.position, strict=False))  # on_joints checked ours are there
        velocities = dict(zip(msg.name, msg.velocity, strict=False))
        self._send([stamped_friction(self.estimator, stamp_seconds(msg.header.stamp),
                                     tilt_angle(positions, self.plant), self.hm_mass,
                                     [velocities[n] for n in self.names])])

    def _send(self, answers: list[StampedFriction]) -> None:
        for answer in answers:
            estimate = answer.estimate
            if estimate is None:
                self.reject("loads_outside_the_model", answer.refused)
                continue
            if estimate.clamped:
                self.reject("tilt_out_of_range", f"tilt {math.degrees(estimate.tilt):.2f} deg outside "
                            "the model's range")
            self.slack = estimate.aux_rope_slack
            terms = estimate.terms
            out = JointFriction()
            to_stamp(answer.time, out.header.stamp)
            out.header.frame_id = "ladle"
            out.joint_names = self.names
            out.normal_force = [t.normal_force for t in terms]
            out.contact_angle_static = [t.contact_angle_static for t in terms]
            out.contact_angle_dynamic = [t.contact_angle_dynamic for t in terms]
            out.coulomb_torque = [t.coulomb for t in terms]
            out.stribeck_torque = [t.stribeck for t in terms]
            out.velocity = list(answer.velocities)
            out.torque = [t.torque(v) for t, v in zip(terms, answer.velocities, strict=True)]
            out.tilt_angle = estimate.tilt
            out.hm_mass = estimate.hm_mass
            self.pub.publish(out)

    def health(self) -> tuple[int, str, dict[str, str]]:
        if self.slack:
            return WARN, "aux rope would be slack (ladle tipping back on its own)", {}
        return super().health()


def main() -> int:
    return run_node(FrictionNode)


if __name__ == "__main__":
    raise SystemExit(main())
