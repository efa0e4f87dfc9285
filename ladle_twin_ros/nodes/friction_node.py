"""friction_node: joint loads (Eq. 5-10) and Coulomb/Stribeck terms (Eq. 2-4) -> twin/friction.

Subscribes ``twin/joint_states`` (tilt = joint 1 + joint 2, joint velocities) and
``twin/pour`` (HM left). Publishes the slowly varying terms every
``publish_period`` of node time; the crane model evaluates Eq. 1 with them at
every physics step.
"""

from __future__ import annotations

import math

from ladle_twin_msgs.msg import JointFriction, PourState
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.friction import joint_friction_terms
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.nodes.common import LATEST_QOS, TWIN_QOS, WARN, TwinNode, run_node


class FrictionNode(TwinNode):
    def __init__(self) -> None:
        super().__init__("friction_node")
        self.declare_parameter("publish_period", 0.2)
        self.loads = LoadModel(self.plant)
        self.names = [j.name for j in self.plant.joints]
        self.pub = self.create_publisher(JointFriction, "twin/friction", TWIN_QOS)
        # Only the newest joint state and HM are used (at each publish): keep one, so a burst of
        # them (fast replay) costs one callback, not one each.
        self.create_subscription(JointState, "twin/joint_states", self.on_joints, LATEST_QOS)
        self.create_subscription(PourState, "twin/pour", self.on_pour, LATEST_QOS)
        self.expect_input("twin/joint_states")
        self.hm_mass = self.plant.hm_mass
        self.latest: JointState | None = None
        self.slack = False
        self.create_timer(float(self.get_parameter("publish_period").value), self.publish)

    def on_joints(self, msg: JointState) -> None:
        t = self.receive("twin/joint_states", msg.header.stamp)
        if t is None:
            return
        try:
            idx = [list(msg.name).index(n) for n in self.names]
        except ValueError:
            self.reject("missing_joint", f"joint_states lacks one of {self.names}")
            return
        values = [msg.position[i] for i in idx] + [msg.velocity[i] for i in idx]
        if not all(math.isfinite(v) for v in values):
            self.reject("non_finite", "NaN/inf in joint_states")
            return
        self.accept("twin/joint_states", t)
        self.latest = msg

    def on_pour(self, msg: PourState) -> None:
        if not (math.isfinite(msg.remaining_mass) and msg.remaining_mass >= 0.0):
            self.reject("bad_pour_state", f"remaining_mass={msg.remaining_mass}")
            return
        self.hm_mass = msg.remaining_mass

    def publish(self) -> None:
        msg = self.latest
        if msg is None:
            return
        names = list(msg.name)
        idx = [names.index(n) for n in self.names]
        tilt = msg.position[idx[0]] + msg.position[idx[1]]
        crane = self.plant.crane
        if not crane.min_tilt <= tilt <= crane.max_tilt:
            self.reject("tilt_out_of_range", f"tilt {math.degrees(tilt):.2f} deg outside the model's range")
            tilt = min(max(tilt, crane.min_tilt), crane.max_tilt)
        volume = min(self.hm_mass / self.plant.hm_density, self.loads.geometry.full_volume)
        loads = self.loads.loads(tilt, volume)
        self.slack = loads.aux_rope_slack
        terms = [joint_friction_terms(f, j) for f, j in zip(loads.joint_normal_forces, self.plant.joints,
                                                             strict=True)]
        out = JointFriction()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = "ladle"
        out.joint_names = self.names
        out.normal_force = [t.normal_force for t in terms]
        out.contact_angle_static = [t.contact_angle_static for t in terms]
        out.contact_angle_dynamic = [t.contact_angle_dynamic for t in terms]
        out.coulomb_torque = [t.coulomb for t in terms]
        out.stribeck_torque = [t.stribeck for t in terms]
        velocities = [msg.velocity[i] for i in idx]
        out.velocity = velocities
        out.torque = [t.torque(v) for t, v in zip(terms, velocities, strict=True)]
        out.tilt_angle = tilt
        out.hm_mass = volume * self.plant.hm_density
        self.pub.publish(out)

    def health(self) -> tuple[int, str, dict[str, str]]:
        if self.slack:
            return WARN, "aux rope would be slack (ladle tipping back on its own)", {}
        return super().health()


def main() -> int:
    return run_node(FrictionNode)


if __name__ == "__main__":
    raise SystemExit(main())
