"""crane_model_node: steps the PyBullet crane on the hoist commands; publishes twin/joint_states.

Subscribes ``crane/hoist_cmd`` (held between updates), ``twin/friction`` (the
Coulomb/Stribeck terms for Eq. 1), ``twin/pour`` (HM left -> ladle mass) and
``crane/load_cells``: a crane's day brings ladle after ladle, and the model's ladle never
leaves its hooks, so each new ladle (:class:`~ladle_twin_ros.core.charges.ChargeTracker`, the
flow's rule) gets a fresh crane, upright, from its hook on, as the offline pipeline replays each
charge on a crane of its own. DDS delivers the topics independently, so the ladle's hook can
reach the node after commands stamped past it, or before commands stamped just ahead of it: a
command stamped past where the next load cell sample is due waits for it (or for the clock's
trail), at most ``CELLS_WAIT`` of wall time, and the fresh crane is built when the model steps to
the hook.
The model is advanced to each command's stamp before the command is applied, so
commands act at the times the PLC stamped them. A timer also advances it to the
node clock minus ``command_latency``: time goes on while the PLC is silent, but a
command that is late by less than that (DDS delivers topics independently, so a
command may arrive after a /clock tick that passed its stamp) is still applied at
its own stamp. Under ``use_sim_time`` this runs in lockstep with ``/clock``.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from ladle_twin_msgs.msg import HoistCommand, JointFriction, LoadCells, PourState
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from ladle_twin_ros.core.charges import Charge, ChargeTracker
from ladle_twin_ros.core.comparison import measured_hm_mass
from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand
from ladle_twin_ros.core.crane_urdf import HM_SURFACE, crane_urdf, hm_surface_transform
from ladle_twin_ros.core.friction import FrictionTerms
from ladle_twin_ros.core.ladle_geometry import charge_capacity
from ladle_twin_ros.core.link_poses import (
    IDENTITY,
    Transform,
    fixed_transforms,
    moving_transforms,
    urdf_joints,
)
from ladle_twin_ros.io.bag import stamp_seconds
from ladle_twin_ros.nodes.common import (
    CELLS_WAIT,
    ERROR,
    LATCHED_QOS,
    LATEST_QOS,
    OK,
    STREAM_QOS,
    TWIN_QOS,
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

MAX_CATCH_UP = 10.0  # s of model time stepped at once before the node reports it is lagging
CELLS_PERIOD_SAMPLES = 10  # load cell stamps the period is taken from (the least step between them)
NEXT_CELLS_MARGIN = 0.9  # of that period: how far past the newest load cells a command is applied


class CraneModelNode(TwinNode[CraneModelParams]):
    def __init__(self) -> None:
        super().__init__(CRANE_MODEL_NODE, CraneModelParams)
        self.model = CraneModel(self.plant, time_step=self.params.time_step)
        self.publish_period = self.params.publish_period
        self.command_latency = self.params.command_latency
        self.pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, TWIN_QOS)
        # the crane drawn from its URDF (a viewer's 3D panel, RViz): its links' poses with every
        # joint state, from the same joint positions
        self.prefix = self.params.frame_prefix
        urdf = crane_urdf(self.plant, display=True, frame_prefix=self.prefix)
        self.urdf_joints = urdf_joints(urdf)
        self.tf_pub = self.create_publisher(TFMessage, TF_TOPIC, 10)
        self.description_pub = self.create_publisher(String, ROBOT_DESCRIPTION_TOPIC, LATCHED_QOS)
        self.description_pub.publish(String(data=urdf))
        bridge_at = (0.0, self.params.runway_position, 0.0)
        root = Transform(WORLD_FRAME, self.prefix + self.model.urdf_root, bridge_at, IDENTITY)
        static = [_transform(t, Time()) for t in (root, *fixed_transforms(self.urdf_joints))]
        self.static_pub = self.create_publisher(TFMessage, TF_STATIC_TOPIC, LATCHED_QOS)
        self.static_pub.publish(TFMessage(transforms=static))  # stamp 0: valid at any time
        # before the commands': a load cell sample and the commands of the same moment are taken
        # cell first, so a new ladle's crane starts at its hook, not at a command after it
        self.ladles = ChargeTracker(self.plant.ladle.empty_mass, charge_capacity(self.plant),
                                    self.plant.charge_limits)
        self.ladle: Charge | None = None  # the ladle on the model's hooks
        # a new ladle's hook, taken when the model steps to it: stepping there at once would make
        # commands stamped just before it, still on their way, late
        self.next_hook: float | None = None
        self.hm_mass_heard: tuple[float, float] | None = None  # (stamp, kg) of the last pour state
        self.cells_stamps: deque[float] = deque(maxlen=CELLS_PERIOD_SAMPLES)  # the newest ones
        # a new ladle shows first in the next load cell sample, one period on: what is stamped
        # before that is the old crane's (load cells sparser than the commands hold few of them)
        self.cells_cover = -math.inf
        self.cells_heard_wall = -math.inf  # when the last came (wall time)
        self.queued: list[tuple[float, DriveCommand]] = []  # commands ahead of the load cells
        self.wanted = -math.inf  # the clock's time less the trail: where the model is to be
        self.create_timer(CELLS_WAIT / 4, self._cells_late, clock=self.wall_clock)
        self.create_subscription(LoadCells, CELLS_TOPIC, self.on_cells, STREAM_QOS)
        self.create_subscription(HoistCommand, HOIST_TOPIC, self.on_command, STREAM_QOS)
        # only the newest friction terms and HM count: a backlog costs one callback, not one each
        self.create_subscription(JointFriction, FRICTION_TOPIC, self.on_friction, LATEST_QOS)
        self.create_subscription(PourState, POUR_TOPIC, self.on_pour, LATEST_QOS)
        self.expect_input(HOIST_TOPIC)
        self.origin: float | None = None  # clock time of model time 0
        # The PyBullet state (rope lengths, joint angles, drive targets) is not kept across a
        # restart: a crane model restarted mid-run starts upright and says so, as an ERROR
        saved = self.checkpoints.load()
        self.lost_state_at: float | None = float(saved["time"]) if saved and "time" in saved else None
        if self.lost_state_at is not None:
            self.get_logger().error(f"restarted mid-run: the crane's state at t = {self.lost_state_at:.2f} s "
                                    "is lost; the model starts over upright (hoist-mode results from here "
                                    "are not valid)")
        self.next_publish = 0.0
        self.lag = 0.0
        self.clamped = 0
        if self.get_parameter("use_sim_time").value:
            # /clock as a subscription created after the command subscription: the executor
            # then takes queued commands before the tick that would step past them (a sim-time
            # timer would run first, whatever was queued).
            self.create_subscription(Clock, CLOCK_TOPIC, self.on_clock, 10)
        else:
            self.create_timer(self.publish_period, self.on_timer)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def advance_to(self, t: float) -> None:
        if self.next_hook is not None and t >= self.next_hook:
            hook, self.next_hook = self.next_hook, None
            self._fresh_crane(hook)
        if self.origin is None:
            self.origin = t
        target = t - self.origin
        behind = target - self.model.state_time
        if behind <= 0.0:
            return
        if behind > MAX_CATCH_UP:
            self.reject("clock_jump", f"clock ran {behind:.1f} s ahead of the model; skipping ahead")
            self.model.skip_to(target - MAX_CATCH_UP)
        wall = time.perf_counter()
        while self.model.state_time < target - 1e-9:
            chunk = min(target, self.next_publish) - self.model.state_time
            self.model.run_for(max(chunk, self.model.dt))
            if self.model.state_time >= self.next_publish - 1e-9:
                self.publish()
                self.next_publish += self.publish_period
        spent = time.perf_counter() - wall
        self.lag = spent / behind if behind > 0 else 0.0
        if self.checkpoint_due():
            self.checkpoints.save({"time": self.origin + self.model.state_time})

    def on_command(self, msg: HoistCommand) -> None:
        t = self.receive(HOIST_TOPIC, msg.header.stamp)
        if t is None:
            return
        command = DriveCommand(msg.main_hoist_rpm, msg.aux_hoist_rpm, msg.main_trolley_speed,
                               msg.aux_trolley_speed)
        if not all(math.isfinite(v) for v in (command.main_hoist_rpm, command.aux_hoist_rpm,
                                              command.main_trolley_speed, command.aux_trolley_speed)):
            self.reject("non_finite_command", "NaN/inf in hoist_cmd; last good command held")
            return
        self.accept(HOIST_TOPIC, t)
        if self.origin is not None and t - self.origin < self.model.state_time - self.model.dt:
            late = self.model.state_time - (t - self.origin)
            self.reject("late_command", f"command {late:.3f} s older than the model; applied now")
        self.queued.append((t, command))  # stamps never go back (receive)
        self._run()

    def _run(self) -> None:
        """Step the model to the clock's time less its trail, and through each queued command
        (applied at its stamp) as far as the load cells have come: a new ladle there gets a fresh
        crane from its hook, and only they tell. The clock's time is not held: what has not come
        by then is late anyway (``command_latency``)."""
        fresh = time.monotonic() - self.cells_heard_wall <= CELLS_WAIT
        limit = max(self.cells_cover, self.wanted) if fresh else math.inf
        while self.queued and self.queued[0][0] <= limit:
            t, command = self.queued.pop(0)
            self.advance_to(t)
            result = self.model.set_command(command)
            if result.clamped:
                self.clamped += 1
                self.reject("clamped_command", f"beyond the drive limits: {', '.join(result.clamped)}")
        if math.isfinite(self.wanted):
            self.advance_to(self.wanted)

    def _cells_late(self) -> None:
        """Load cells late or lost (a PLC outage): go on without them."""
        if self.queued and time.monotonic() - self.cells_heard_wall > CELLS_WAIT:
            self._run()

    def on_cells(self, msg: LoadCells) -> None:
        self.heard(CELLS_TOPIC)
        if not (math.isfinite(msg.main_hoist_kg) and math.isfinite(msg.aux_hoist_kg)):
            return  # no ladle to tell from it (the flow and the comparator report such samples)
        t = stamp_seconds(msg.header.stamp)
        heard_before = math.isfinite(self.cells_heard_wall)
        self.cells_heard_wall = time.monotonic()
        if not self.cells_stamps or t > self.cells_stamps[-1]:
            self.cells_stamps.append(t)
            period = min((b - a for a, b in itertools.pairwise(self.cells_stamps)), default=0.0)
            self.cells_cover = t + NEXT_CELLS_MARGIN * period
        self.ladles.add_cells(t, measured_hm_mass(msg.main_hoist_kg, msg.aux_hoist_kg, self.plant))
        ladle = self.ladles.current
        # a ladle on the hooks from the first sample heard is the one the model started with (a
        # run begun, or this node restarted, mid-charge): no new ladle, nothing to restore
        if ladle is not None and ladle is not self.ladle and heard_before:
            model_at = None if self.origin is None else self.origin + self.model.state_time
            if model_at is None or ladle.hooked_at <= model_at or ladle.hooked_at - model_at > MAX_CATCH_UP:
                self._fresh_crane(ladle.hooked_at)
            else:
                self.next_hook = ladle.hooked_at
        self.ladle = ladle if ladle is not None else self.ladle
        self._run()  # the commands that waited for these load cells

    def _fresh_crane(self, hooked_at: float) -> None:
        """A new ladle on the hooks at ``hooked_at``: the crane as built, upright, holding the
        drives' command, from then on (or from the model's time, if it is past that already)."""
        if self.origin is None:  # the model has not stepped: it is the crane as built
            self.origin = hooked_at
            return
        if hooked_at - (self.origin + self.model.state_time) > MAX_CATCH_UP:
            # a stamp far ahead of the model (a PLC clock glitch) moves no clock: the crane starts now
            hooked_at = self.origin + self.model.state_time
        else:
            self.advance_to(hooked_at)  # the last ladle up to the new one's hook
        start = max(hooked_at, self.origin + self.model.state_time)
        command = self.model.command
        self.model.close()
        self.model = CraneModel(self.plant, time_step=self.params.time_step)
        self.model.set_command(command)
        self.origin, self.next_publish = start, 0.0
        if self.hm_mass_heard is not None and self.hm_mass_heard[0] >= start:
            self.model.set_hm_mass(self.hm_mass_heard[1])  # the new ladle's, heard before its hook
        if self.lost_state_at is not None:
            self.get_logger().info(f"a new ladle hooked at t = {hooked_at:.1f} s: a fresh crane, so the "
                                   "state lost at the restart no longer matters")
            self.lost_state_at = None

    def on_friction(self, msg: JointFriction) -> None:
        try:
            terms = [FrictionTerms(msg.normal_force[i], msg.coulomb_torque[i], msg.stribeck_torque[i],
                                   msg.contact_angle_static[i], msg.contact_angle_dynamic[i],
                                   self.plant.joints[i].velocity_tolerance) for i in range(4)]
            self.model.set_friction_terms(terms)
        except (IndexError, ValueError) as exc:
            self.reject("bad_friction_terms", str(exc))

    def on_pour(self, msg: PourState) -> None:
        t = stamp_seconds(msg.header.stamp)
        if self.origin is not None and t < self.origin:
            return  # the last ladle's
        try:
            self.model.set_hm_mass(msg.remaining_mass)
        except ValueError as exc:
            self.reject("bad_pour_state", str(exc))
            return
        self.hm_mass_heard = (t, msg.remaining_mass)

    def on_timer(self) -> None:
        self._tick(self._now())

    def on_clock(self, msg: Clock) -> None:
        self._tick(stamp_seconds(msg.clock))

    def _tick(self, now: float) -> None:
        if self.origin is None:
            self.origin = now  # model time 0 is the first time seen, not that minus the trail
        self.wanted = now - self.command_latency
        self._run()

    def publish(self) -> None:
        assert self.origin is not None
        s = self.model.state()
        msg = JointState()
        to_stamp(self.origin + s.time, msg.header.stamp)
        msg.header.frame_id = self.prefix + "bridge"
        msg.name = list(s.joint_names)
        msg.position = list(s.position)
        msg.velocity = list(s.velocity)
        msg.effort = list(s.effort)
        self.pub.publish(msg)
        self.ladles.add_tilt(self.origin + s.time, s.tilt)
        if not self.tf_pub.get_subscription_count():
            return  # poses for no viewer cost the lockstep time (a replay has none)
        positions = dict(zip(s.joint_names, s.position, strict=True))
        surface = Transform(self.prefix + "ladle", self.prefix + HM_SURFACE,
                            *hm_surface_transform(self.plant, s.tilt, self.model.free_surface_level))
        links = [*moving_transforms(self.urdf_joints, positions), surface]
        self.tf_pub.publish(TFMessage(transforms=[_transform(t, msg.header.stamp) for t in links]))

    def health(self) -> tuple[int, str, dict[str, str]]:
        s = self.model.state()
        values = {"tilt_deg": f"{math.degrees(s.tilt):.3f}", "loop_error_mm": f"{s.loop_error * 1e3:.4f}",
                  "hm_mass_kg": f"{s.hm_mass:.0f}", "wall_per_model_second": f"{self.lag:.3f}"}
        if self.lost_state_at is not None:
            values["lost_state_at"] = f"{self.lost_state_at:.3f}"
            return ERROR, (f"restarted mid-run: state at t = {self.lost_state_at:.1f} s lost, "
                           "hoist-mode results not valid"), values
        if s.loop_error > 1e-3:
            return ERROR, f"loop closure error {s.loop_error * 1e3:.2f} mm", values
        if self.lag > 1.0:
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
