"""PyBullet multibody model of the charging crane and ladle (paper Sect. 2.1-2.2, 2.5).

The crane is one multibody loaded from :func:`crane_urdf` (DIRECT mode, fixed
step): main and aux trolleys and hoists as prismatic joints, the four load-end
revolute joints of Table 1 with Brown-McPhee friction (Eq. 1) applied as joint
torques at every step, and the aux pin <-> ladle loop closed by a fixed
constraint. Hot metal is a link fixed to the ladle whose mass follows the pour;
its weight is moved from the link's fixed centre of mass to the true centre of
mass of the tilted liquid (from :class:`LadleGeometry`) by a pair of external
forces, so the moments of Eq. 6 act in the multibody too.

Drives follow the PLC's commands: hoist drum rpm -> rope speed (drum diameter,
reeving) and trolley speeds, held between updates, integrated to a commanded
position that an outer position loop (gain ``POSITION_GAIN``) tracks with
velocity motors, so the drives do not creep under load. PyBullet pitfalls
handled here (see PLATFORM_NOTES): default velocity motors disabled on the
friction joints, hidden damping set to 0, inertia taken from the URDF, the
solver run to its full iteration count (``solverResidualThreshold=0``: with the
default early exit the hoists lag their command by half under a 470 t load).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field

import pybullet as pb

from ladle_twin_ros.core.crane_urdf import (
    AUX_HOIST,
    AUX_TROLLEY,
    MAIN_HOIST,
    MAIN_TROLLEY,
    aux_pin_in_ladle,
    crane_urdf,
    ladle_shell_mass,
)
from ladle_twin_ros.core.friction import (
    EXPLICIT_MAX_STEP,
    FrictionEstimator,
    FrictionTerms,
    check_time_step,
)
from ladle_twin_ros.core.kinematics import aux_pin_offset, tilt_angle
from ladle_twin_ros.core.ladle_geometry import LadleGeometry
from ladle_twin_ros.core.link_poses import root_link, urdf_joints
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, non_negative

POSITION_GAIN = 2.0  # 1/s, outer position loop of the hoists and trolleys
DRIVE_FORCE = 1.0e8  # N, drive motor force limit (>> the 4.7 MN full load)
LOOP_FORCE = 1.0e9  # N, loop constraint force limit (>= 10x the largest load)
SOLVER_ITERATIONS = 50
DRIVE_UPDATE_PERIOD = 0.01  # s, outer position loop update period
HM_COM_UPDATE_PERIOD = 0.1  # s: the liquid's centre of mass moves slowly (tilt rates < 1 deg/s)


@dataclass(frozen=True)
class DriveCommand:
    """Held PLC command: drum speeds (+ = hoist up) and trolley speeds (m/s)."""

    main_hoist_rpm: float = 0.0
    aux_hoist_rpm: float = 0.0
    main_trolley_speed: float = 0.0
    aux_trolley_speed: float = 0.0

    @property
    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.main_hoist_rpm, self.aux_hoist_rpm,
                                              self.main_trolley_speed, self.aux_trolley_speed))


@dataclass(frozen=True)
class CommandResult:
    accepted: bool
    clamped: tuple[str, ...] = ()
    reason: str = ""


@dataclass(frozen=True)
class CraneState:
    time: float  # s
    joint_names: tuple[str, ...]
    position: tuple[float, ...]  # m or rad, in joint_names order
    velocity: tuple[float, ...]
    effort: tuple[float, ...]  # friction torque applied (N m) for the 4 friction joints, 0 otherwise
    tilt: float  # rad, "Angle Actual": ladle rotation plus main hook swing
    loop_error: float  # m, distance between the aux pin as seen from the two chains
    hm_mass: float  # kg held in the model
    friction_terms: tuple[FrictionTerms, ...] = field(default=())


class CraneModel:
    """The crane and ladle in PyBullet, stepped at a fixed ``time_step``, built holding ``hm_mass``
    at ``tilt`` (rad; upright by default, a crane taking over a ladle mid-pour otherwise)."""

    def __init__(
        self,
        plant: Plant,
        time_step: float = 1.0e-3,
        hm_mass: float | None = None,
        friction: bool = True,
        geometry: LadleGeometry | None = None,
        tilt: float = 0.0,
    ) -> None:
        check_time_step(time_step)
        self.plant = plant
        self.dt = time_step
        self.friction_enabled = friction
        self.geometry = geometry or LadleGeometry(plant.ladle)
        self._friction = FrictionEstimator(plant, self.geometry)
        self._hm_mass = plant.hm_mass if hm_mass is None else non_negative("hm_mass", hm_mass)
        if self._hm_mass / plant.hm_density > self.geometry.full_volume:
            raise InputError(f"hm_mass={self._hm_mass} kg does not fit in the ladle")
        if not plant.crane.min_tilt <= tilt <= plant.crane.max_tilt:
            raise InputError(f"tilt={math.degrees(tilt):.2f} deg is outside the model's range")
        upright = self.geometry.liquid(0.0, self._hm_mass / plant.hm_density)
        self._hm_link_com_z = upright.com_z if self._hm_mass > 0 else plant.ladle.empty_com_height
        self._client = pb.connect(pb.DIRECT)
        self._time = 0.0
        self._step_count = 0
        self._build(tilt)

    # --- construction -------------------------------------------------------------------------
    def _build(self, tilt: float) -> None:
        c = self._client
        plant, crane = self.plant, self.plant.crane
        pb.setGravity(0.0, 0.0, -plant.gravity, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, solverResidualThreshold=0.0,
                                     physicsClientId=c)
        text = crane_urdf(plant, hm_mass=max(self._hm_mass, 1.0), hm_com_height=self._hm_link_com_z)
        self.urdf_root = root_link(urdf_joints(text))
        fd, path = tempfile.mkstemp(suffix=".urdf")
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            self.body = pb.loadURDF(path, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                                    physicsClientId=c)
        finally:
            os.unlink(path)
        self.joint_index = {
            pb.getJointInfo(self.body, i, physicsClientId=c)[1].decode(): i
            for i in range(pb.getNumJoints(self.body, physicsClientId=c))
        }
        for link in range(-1, pb.getNumJoints(self.body, physicsClientId=c)):
            pb.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              physicsClientId=c)
        self.friction_joints = tuple(j.name for j in plant.joints)
        self.drive_joints = (MAIN_TROLLEY, MAIN_HOIST, AUX_TROLLEY, AUX_HOIST)
        self.joint_names = self.drive_joints + self.friction_joints
        self._state_ids = [self.joint_index[n] for n in self.joint_names]
        self._friction_ids = [self.joint_index[n] for n in self.friction_joints]
        self._drive_ids = [self.joint_index[n] for n in self.drive_joints]
        self._ladle_link = self.joint_index[plant.joints[1].name]
        self._hm_link = self.joint_index["hot_metal_fixed"]
        self._pin_link = self.joint_index[plant.joints[2].name]
        for jid in self._friction_ids:
            pb.setJointMotorControl2(self.body, jid, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
        # Start at ``tilt`` (upright as built), hooks vertical, aux pin under the aux trolley: the
        # ladle turned on its trunnion (joint 2) and the aux pin on its hook (joint 3) by the tilt.
        pin_x, _, pin_z = aux_pin_in_ladle(plant)
        tilted_x, tilted_z = (float(v) for v in aux_pin_offset(tilt, plant))
        z_trunnion = crane.boom_height - crane.main_rope_length - crane.main_hook_length
        aux_rope = crane.boom_height - (z_trunnion + tilted_z + crane.aux_hook_length)
        self._target = {MAIN_TROLLEY: 0.0, MAIN_HOIST: crane.main_rope_length,
                        AUX_TROLLEY: tilted_x, AUX_HOIST: aux_rope}
        for name, value in self._target.items():
            pb.resetJointState(self.body, self.joint_index[name], value, physicsClientId=c)
        for joint in plant.joints[1:3]:
            pb.resetJointState(self.body, self.joint_index[joint.name], tilt, physicsClientId=c)
        shell = ladle_shell_mass(plant)
        constraint = pb.createConstraint(
            self.body, self._ladle_link, self.body, self._pin_link, pb.JOINT_FIXED, [0.0, 0.0, 0.0],
            [pin_x - shell.com[0], 0.0, pin_z - shell.com[2]], [0.0, 0.0, 0.0], physicsClientId=c)
        pb.changeConstraint(constraint, maxForce=LOOP_FORCE, physicsClientId=c)
        self._command = DriveCommand()
        self._speeds = {name: 0.0 for name in self.drive_joints}
        self._terms: tuple[FrictionTerms, ...] = self._friction.at(tilt, self._hm_mass).terms
        self._torques = [0.0] * 4
        self._com_shift = (0.0, 0.0)  # true HM centre of mass in the ladle frame (x, z from trunnion)
        self._level: float | None = None  # last free-surface level, warm-starts the next search
        self._update_hm_com(tilt)
        self._drive()

    def close(self) -> None:
        if self._client >= 0:
            pb.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> CraneModel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- inputs -------------------------------------------------------------------------------
    def set_command(self, command: DriveCommand) -> CommandResult:
        """Hold ``command`` until the next one. NaN/inf -> rejected, last good command kept;
        beyond the drive limits -> clamped, and the clamped fields are reported."""
        if not command.is_finite:
            return CommandResult(False, reason="non-finite value in the command; last good command held")
        crane = self.plant.crane
        clamped: list[str] = []

        def clamp(name: str, value: float, limit: float) -> float:
            if abs(value) > limit:
                clamped.append(name)
                return math.copysign(limit, value)
            return value

        held = DriveCommand(
            clamp("main_hoist_rpm", command.main_hoist_rpm, crane.max_hoist_rpm),
            clamp("aux_hoist_rpm", command.aux_hoist_rpm, crane.max_hoist_rpm),
            clamp("main_trolley_speed", command.main_trolley_speed, crane.max_trolley_speed),
            clamp("aux_trolley_speed", command.aux_trolley_speed, crane.max_trolley_speed),
        )
        self._command = held
        # Rope joints are lengths: hoisting up (+ rpm) shortens the rope.
        self._speeds = {
            MAIN_TROLLEY: held.main_trolley_speed,
            MAIN_HOIST: -crane.rope_speed(held.main_hoist_rpm),
            AUX_TROLLEY: held.aux_trolley_speed,
            AUX_HOIST: -crane.rope_speed(held.aux_hoist_rpm),
        }
        return CommandResult(True, tuple(clamped))

    @property
    def command(self) -> DriveCommand:
        return self._command

    def set_friction_terms(self, terms: Sequence[FrictionTerms]) -> None:
        """Latest load-dependent Coulomb/Stribeck terms of joints 1..4 (from the friction estimator)."""
        self.check_friction_terms(terms)
        self._terms = tuple(terms)

    @staticmethod
    def check_friction_terms(terms: Sequence[FrictionTerms]) -> None:
        """Raises InputError unless ``terms`` are terms the model can take."""
        if len(terms) != 4:
            raise InputError(f"terms: need 4 joints' terms, got {len(terms)}")
        for t in terms:
            for name in ("coulomb", "stribeck", "velocity_tolerance"):
                value = getattr(t, name)
                if not (math.isfinite(value) and value >= 0.0):
                    raise InputError(f"terms.{name} must be finite and >= 0, got {value!r}")
            if t.velocity_tolerance == 0.0:
                raise InputError("terms.velocity_tolerance must be > 0")

    def check_hm_mass(self, hm_mass: float) -> float:
        """``hm_mass`` (kg) if the ladle can hold it; InputError else."""
        m = non_negative("hm_mass", hm_mass)
        if m / self.plant.hm_density > self.geometry.full_volume:
            raise InputError(f"hm_mass={m} kg does not fit in the ladle")
        return m

    def set_hm_mass(self, hm_mass: float) -> None:
        """Hot metal now in the ladle (from the flow estimator), kg."""
        m = self.check_hm_mass(hm_mass)
        self._hm_mass = m
        link = max(m, 1.0)
        inertia = pb.getDynamicsInfo(self.body, self._hm_link, physicsClientId=self._client)[2]
        scale = link / max(pb.getDynamicsInfo(self.body, self._hm_link, physicsClientId=self._client)[0], 1.0)
        pb.changeDynamics(self.body, self._hm_link, mass=link,
                          localInertiaDiagonal=[i * scale for i in inertia], physicsClientId=self._client)
        self._update_hm_com(self.tilt())


    def _update_hm_com(self, tilt: float) -> None:
        if self._hm_mass <= 0.0:
            self._com_shift = (0.0, self._hm_link_com_z - self.plant.ladle.trunnion_height)
            return
        t = min(max(tilt, self.plant.crane.min_tilt), self.plant.crane.max_tilt)
        liquid = self.geometry.liquid(t, self._hm_mass / self.plant.hm_density, self._level)
        self._level = liquid.level
        self._com_shift = (liquid.com_x, liquid.com_z - self.plant.ladle.trunnion_height)

    # --- stepping -----------------------------------------------------------------------------
    def _drive(self) -> None:
        """Integrate the held speeds into targets; velocity motors track them (outer P loop)."""
        c = self._client
        states = pb.getJointStates(self.body, self._drive_ids, physicsClientId=c)
        velocities = []
        for name, st in zip(self.drive_joints, states, strict=True):
            velocities.append(self._speeds[name] + POSITION_GAIN * (self._target[name] - st[0]))
        pb.setJointMotorControlArray(self.body, self._drive_ids, pb.VELOCITY_CONTROL,
                                     targetVelocities=velocities, forces=[DRIVE_FORCE] * 4,
                                     physicsClientId=c)

    def _clamp_targets(self) -> None:
        crane = self.plant.crane
        for name in (MAIN_HOIST, AUX_HOIST):
            self._target[name] = min(max(self._target[name], crane.min_rope_length), crane.max_rope_length)

    def step(self, steps: int = 1) -> None:  # noqa: PLR0915 (a loop unrolled by hand, see below)
        """Advance ``steps`` fixed steps with friction in the loop (Eq. 1 at every step).

        The loop is written out by hand (no helper calls): it runs 1000 times per
        simulated second, and its Python cost must stay well below PyBullet's.
        """
        c, body, dt = self._client, self.body, self.dt
        every = max(1, round(DRIVE_UPDATE_PERIOD / dt))
        com_every = max(1, round(HM_COM_UPDATE_PERIOD / dt))
        link_com_z = self._hm_link_com_z - self.plant.ladle.trunnion_height
        weight = self._hm_mass * self.plant.gravity
        up, down = [0.0, 0.0, weight], [0.0, 0.0, -weight]
        coef = [(t.coulomb, t.stribeck - t.coulomb, 1.0 / t.velocity_tolerance) for t in self._terms]
        (fc1, ds1, iv1), (fc2, ds2, iv2), (fc3, ds3, iv3), (fc4, ds4, iv4) = coef
        ids = self._friction_ids
        friction_ids = self._friction_ids
        hm_link = self._hm_link
        tanh, cos, sin = math.tanh, math.cos, math.sin
        torques = self._torques
        friction = self.friction_enabled
        count = self._step_count
        get_states, set_motors, push, advance = (
            pb.getJointStates, pb.setJointMotorControlArray, pb.applyExternalForce, pb.stepSimulation)
        torque_mode, velocity_mode, world = pb.TORQUE_CONTROL, pb.VELOCITY_CONTROL, pb.WORLD_FRAME
        implicit = dt > EXPLICIT_MAX_STEP
        stribeck = [t.stribeck for t in self._terms]
        zeros = [0.0] * 4
        for _ in range(steps):
            if count % every == 0:
                # The motors hold their target velocity between updates, so the targets
                # are integrated over the update period here rather than every step.
                for name, target in self._target.items():
                    self._target[name] = target + self._speeds[name] * every * dt
                self._clamp_targets()
                self._drive()
            st = get_states(body, ids, physicsClientId=c)
            q1, q2 = st[0][0], st[1][0]
            if friction and implicit:
                # Implicit stick phase: inside |v| < v_d a velocity motor holds the joint still with
                # at most F_S (the peak of Eq. 1 there); outside, Eq. 1 as an explicit torque. An
                # explicit Eq. 1 would flip +-F_S every step at this step size (PLATFORM_NOTES).
                holds, pushes, torques = [], [], []
                for (_, vel, _, applied), (fc, ds, iv), fs in zip(st, coef, stribeck, strict=True):
                    x = vel * iv
                    if -1.0 < x < 1.0:
                        holds.append(fs)
                        pushes.append(0.0)
                        torques.append(applied)  # what the holding motor applied last step
                    else:
                        holds.append(0.0)
                        pushes.append(-(fc * tanh(4.0 * x) + ds * x / (0.25 * x * x + 0.75) ** 2))
                        torques.append(pushes[-1])
                set_motors(body, friction_ids, velocity_mode, targetVelocities=zeros, forces=holds,
                           physicsClientId=c)
                set_motors(body, friction_ids, torque_mode, forces=pushes, physicsClientId=c)
            elif friction:
                # Eq. 1 per joint, opposing the joint velocity.
                x1, x2, x3, x4 = st[0][1] * iv1, st[1][1] * iv2, st[2][1] * iv3, st[3][1] * iv4
                torques = [
                    -(fc1 * tanh(4.0 * x1) + ds1 * x1 / (0.25 * x1 * x1 + 0.75) ** 2),
                    -(fc2 * tanh(4.0 * x2) + ds2 * x2 / (0.25 * x2 * x2 + 0.75) ** 2),
                    -(fc3 * tanh(4.0 * x3) + ds3 * x3 / (0.25 * x3 * x3 + 0.75) ** 2),
                    -(fc4 * tanh(4.0 * x4) + ds4 * x4 / (0.25 * x4 * x4 + 0.75) ** 2),
                ]
                set_motors(body, friction_ids, torque_mode, forces=torques, physicsClientId=c)
            if weight > 0.0:
                # Move the HM weight from the link's centre of mass to the liquid's true one:
                # lift it at the one, hang it at the other. The pair is a couple, so only the
                # points' offset matters, not where the trunnion is.
                phi = q1 + q2
                cp, sp = cos(phi), sin(phi)
                cx, cz = self._com_shift
                push(body, hm_link, up, [sp * link_com_z, 0.0, cp * link_com_z], world, physicsClientId=c)
                push(body, hm_link, down, [cp * cx + sp * cz, 0.0, cp * cz - sp * cx], world,
                     physicsClientId=c)
            advance(physicsClientId=c)
            count += 1
            if weight > 0.0 and count % com_every == 0:
                self._update_hm_com(q1 + q2)
        self._step_count = count
        self._torques = torques
        self._time = count * dt

    def run_for(self, duration: float) -> None:
        self.step(max(0, round(duration / self.dt)))

    @property
    def state_time(self) -> float:
        """Model time, s."""
        return self._time

    def skip_to(self, model_time: float) -> None:
        """Jump the model clock forward without stepping (after a clock jump)."""
        steps = max(self._step_count, round(model_time / self.dt))
        self._step_count = steps
        self._time = steps * self.dt

    # --- outputs ------------------------------------------------------------------------------
    def tilt(self) -> float:
        """The paper's "Angle Actual": ladle rotation on the trunnion plus main hook swing (rad)."""
        q = pb.getJointStates(self.body, self._friction_ids[:2], physicsClientId=self._client)
        positions = {name: s[0] for name, s in zip(self.friction_joints[:2], q, strict=True)}
        return tilt_angle(positions, self.plant)

    @property
    def free_surface_level(self) -> float | None:
        """The HM's free surface: the level u of :meth:`LadleGeometry.liquid` (None: no HM)."""
        return self._level if self._hm_mass > 0.0 else None

    def link_frames(self) -> dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]:
        """Each URDF link's frame in the world (PyBullet's own forward kinematics): position, m,
        and orientation (x, y, z, w); the fixed base link at the origin."""
        c = self._client
        n = pb.getNumJoints(self.body, physicsClientId=c)
        names = [pb.getJointInfo(self.body, i, physicsClientId=c)[12].decode() for i in range(n)]
        states = pb.getLinkStates(self.body, list(range(n)), computeForwardKinematics=True, physicsClientId=c)
        frames = {name: (tuple(st[4]), tuple(st[5])) for name, st in zip(names, states, strict=True)}
        base, orientation = pb.getBasePositionAndOrientation(self.body, physicsClientId=c)
        return {self.urdf_root: (tuple(base), tuple(orientation)), **frames}

    def state(self) -> CraneState:
        states = pb.getJointStates(self.body, self._state_ids, physicsClientId=self._client)
        pos = tuple(float(s[0]) for s in states)
        vel = tuple(float(s[1]) for s in states)
        effort = (0.0,) * 4 + tuple(float(t) for t in self._torques)
        q = dict(zip(self.joint_names, pos, strict=True))
        return CraneState(self._time, self.joint_names, pos, vel, effort,
                          tilt_angle(q, self.plant),
                          self._loop_error(q), self._hm_mass, self._terms)

    def _loop_error(self, q: dict[str, float]) -> float:
        """Aux pin from the main chain vs from the aux chain, from joint positions (m)."""
        crane = self.plant.crane
        j1, j2, _j3, j4 = self.friction_joints
        a, b = crane.main_hook_length, crane.aux_hook_length
        tx = q[MAIN_TROLLEY] - a * math.sin(q[j1])
        tz = crane.boom_height - q[MAIN_HOIST] - a * math.cos(q[j1])
        pin_x, pin_z = aux_pin_offset(q[j1] + q[j2], self.plant)
        px, pz = tx + float(pin_x), tz + float(pin_z)
        ax = q[AUX_TROLLEY] - b * math.sin(q[j4])
        az = crane.boom_height - q[AUX_HOIST] - b * math.cos(q[j4])
        return math.hypot(px - ax, pz - az)

    def update_friction_from_loads(self) -> None:
        """Recompute the terms from Eq. 5-10 at the current tilt and HM (stand-in for the
        friction estimator when the model runs alone)."""
        self._terms = self._friction.at(self.tilt(), self._hm_mass).terms
