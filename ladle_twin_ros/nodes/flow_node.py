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
import time
from dataclasses import asdict
from typing import Any

from ladle_twin_msgs.msg import FlowEstimate, LadleAngle, LoadCells, PourState
from sensor_msgs.msg import JointState

from ladle_twin_ros.core.charges import Charge, ChargeTracker, charge_limits
from ladle_twin_ros.core.comparison import measured_hm_mass
from ladle_twin_ros.core.flow import STAMP_TOLERANCE, AngleDrivenFlow, FlowCheckpoint, FlowState
from ladle_twin_ros.core.kinematics import tilt_angle
from ladle_twin_ros.core.ladle_geometry import charge_capacity, tables_for
from ladle_twin_ros.nodes.common import (
    CELLS_WAIT,
    CHECKPOINT_PERIOD,
    LATEST_QOS,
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
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CELLS_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    JOINT_STATES_TOPIC,
    POUR_TOPIC,
    pour_state_fields,
)

PENDING_WITHOUT_LADLE = 50  # tilt samples kept while no ladle is hooked (the next one's start)


class FlowNode(TwinNode[FlowParams]):
    def __init__(self) -> None:
        super().__init__("flow_node", FlowParams)
        self.mode = self.params.mode
        self.c_configured = self.params.coefficient(self.plant.flow_resistance_coefficient)
        self.c = self.c_configured  # adapt_c: the estimate's, from the charge's configured c on
        self.dt = self.params.integration_step
        self.publish_every = self.params.publish_every
        self.initial: float | None = None  # the current charge's HM at its start, once weighed
        # the crane's day: each charge is weighed, poured and compared on its own
        self.tracker = ChargeTracker(self.plant.ladle.empty_mass, charge_capacity(self.plant),
                                     charge_limits(self.plant, self.params.weigh_window))
        self.charge: Charge | None = None  # the charge being integrated (its ladle on the hooks)
        self.charge_id = 0  # its number (0: none yet)
        self.flow: AngleDrivenFlow | None = None
        self.pending: list[tuple[float, float]] = []
        self.cells_until = -math.inf  # the newest load cell stamp heard
        self.held: tuple[float, float] | None = None  # (stamp, wall time) of the tilt waiting for load cells
        self.create_timer(CELLS_WAIT / 4, self._cells_late, clock=self.wall_clock)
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
        if self.params.adapt_c:
            # the newest estimate of this charge's c, while it pours (estimator_node, --adapt-c)
            self.create_subscription(FlowEstimate, FLOW_ESTIMATE_TOPIC, self.on_estimate, LATEST_QOS)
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
            charge = Charge(**saved["charge"])
            self.initial = float(saved["initial"])
            self.flow = self._new_flow()
            self.flow.resume(checkpoint)
        except (KeyError, TypeError, ValueError) as exc:
            self.initial, self.flow = None, None
            self.get_logger().error(f"checkpoint {self.checkpoints.path} unusable ({exc}): starting clean")
            return
        held = self.initial - checkpoint.poured_volume * self.plant.hm_density
        self.tracker.resume(charge, held)
        self.charge, self.charge_id = charge, charge.charge_id
        self.resumed_at = checkpoint.time
        self.get_logger().warning(
            f"restarted mid-pour: resumed charge {charge.charge_id} from the checkpoint at t = "
            f"{checkpoint.time:.2f} s ({checkpoint.poured_volume * self.plant.hm_density / 1e3:.1f} t of "
            f"{self.initial / 1e3:.1f} t poured); tilts missed while down are interpolated")

    def on_cells(self, msg: LoadCells) -> None:
        self.heard(CELLS_TOPIC)
        if not (math.isfinite(msg.main_hoist_kg) and math.isfinite(msg.aux_hoist_kg)):
            self.reject("non_finite_load_cells", "NaN/inf load cell value")
            return
        refused = len(self.tracker.refused)
        t = stamp_seconds(msg.header.stamp)
        self.tracker.add_cells(t, measured_hm_mass(msg.main_hoist_kg, msg.aux_hoist_kg, self.plant))
        self.cells_until = max(self.cells_until, t)
        if len(self.tracker.refused) > refused:
            self.reject("implausible_charge", f"{self.tracker.refused[-1]}; weighing again from here")
        self._follow_charge()
        self._drain()

    def _follow_charge(self) -> None:
        """Start the flow of a newly hooked ladle; take its weighed mass once the tracker has it."""
        charge = self.tracker.current
        if charge is None:
            return
        # a new ladle (a lift without a pour gives its number to the next ladle: by identity)
        if charge is not self.charge:
            self.charge, self.charge_id = charge, charge.charge_id
            self.initial, self.flow, self.count, self.resumed_at = None, None, 0, None
            self.c = self.c_configured
            # tilts of the ladle before belong to its charge, not to this one
            self.pending = [p for p in self.pending if p[0] >= charge.hooked_at - STAMP_TOLERANCE]
            if charge.charge_id > 1:
                self.get_logger().info(f"charge {charge.charge_id}: a ladle hooked at t = "
                                       f"{charge.hooked_at:.1f} s")
        if self.initial is None and self.params.initial_hm_mass > 0:  # given: not weighed
            self.initial = self.params.initial_hm_mass
            self._drain()
        elif self.initial is None and charge.initial_hm_mass is not None:
            self.initial = charge.initial_hm_mass
            self.get_logger().info(f"charge {charge.charge_id} weighed from the load cells: "
                                   f"{charge.initial_hm_mass / 1e3:.1f} t")
            self._drain()

    def on_estimate(self, msg: FlowEstimate) -> None:
        if msg.charge_id == self.charge_id and msg.pouring and self.flow is not None:
            self.c = msg.flow_resistance_coefficient
            self.flow.set_c(self.c)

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
        self.tracker.add_tilt(t, tilt)
        self.pending.append((t, tilt))
        if self.tracker.current is None:
            del self.pending[:-PENDING_WITHOUT_LADLE]  # between ladles: kept only for the next hook
        self._follow_charge()
        self._drain()

    def _cells_late(self) -> None:
        """Load cells late or lost (a PLC outage, a restarted reader): integrate the waiting tilt."""
        if self.held is not None and time.monotonic() - self.held[1] > CELLS_WAIT:
            self._drain(wait_for_cells=False)

    def _drain(self, wait_for_cells: bool = True) -> None:
        charge = self.tracker.current
        if self.initial is None or charge is None or charge is not self.charge:
            return  # not weighed yet, or the ladle is set down
        if self.flow is None:
            self.flow = self._new_flow()
        # Hoist mode, weighing from the load cells: tilts from before the weighing started (a
        # restarted node gets the crane's kept history) must not be integrated against a charge
        # weighed after them; resumed, those up to the checkpoint are integrated already.
        since = charge.weighed_at if self.mode == "hoist" else None
        # A tilt is integrated once the load cells have reached its stamp: a new ladle there (a
        # splice) ends this charge first, so its tilt is the next charge's. Load cells late or
        # missing hold back the newest tilt only, and for CELLS_WAIT at most.
        wait = wait_for_cells and bool(self.pending) and self.pending[-1][0] > self.cells_until
        held = [self.pending.pop()] if wait else []
        if not held:
            self.held = None
        elif self.held is None or self.held[0] != held[0][0]:
            self.held = (held[0][0], time.monotonic())
        integrated = bool(self.pending)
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
        self.pending = held
        # saved after what was integrated (a drain with nothing new must not use up the period)
        if integrated and self.checkpoint_due(CHECKPOINT_PERIOD):
            checkpoint = self.flow.checkpoint()
            if checkpoint is not None:
                self.checkpoints.save({"initial": self.initial, "flow": asdict(checkpoint),
                                       "charge": asdict(charge)})

    def publish(self, s: FlowState) -> None:
        assert self.initial is not None
        msg = PourState()
        to_stamp(s.time, msg.header.stamp)
        msg.header.frame_id = "ladle"
        msg.charge_id = self.charge_id
        msg.resumed = self.resumed_at is not None
        for name, value in pour_state_fields(s, self.initial, self.c, self.plant.hm_density).items():
            setattr(msg, name, value)
        self.pub.publish(msg)

    def health(self) -> tuple[int, str, dict[str, str]]:
        if self.tracker.current is None and self.charge_id:
            level, message, values = super().health()
            values["charge_id"] = str(self.charge_id)
            done = f"charge {self.charge_id} done; no ladle on the hooks"
            return level, message if level != OK else done, values
        if self.initial is None:
            return WARN, "waiting to weigh the charge from the load cells", {}
        level, message, values = super().health()
        values["initial_hm_mass_kg"] = f"{self.initial:.0f}"
        values["charge_id"] = str(self.charge_id)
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
