"""Revolute joint friction: Brown-McPhee torque (Eq. 1) with Coulomb and Stribeck
terms from the joint geometry and normal force (Eq. 2-4)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from ladle_twin_ros.core.ladle_geometry import LadleGeometry
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.core.plant import JointSpec, Plant
from ladle_twin_ros.core.validation import InputError, finite, non_negative, positive


def brown_mcphee_torque(
    velocity: float, coulomb: float, stribeck: float, velocity_tolerance: float
) -> float:
    """Eq. 1: F_T = F_C tanh(4 v/v_d) + (F_S - F_C) (v/v_d) / ((v/v_d)^2/4 + 3/4)^2.

    Odd in ``velocity`` and continuous through zero; ``|F_T|`` peaks at F_S near
    v = v_d and tends to F_C for |v| >> v_d. The sign is that of ``velocity``: the
    caller applies ``-F_T`` to oppose the motion.
    """
    x = velocity / velocity_tolerance
    return coulomb * math.tanh(4.0 * x) + (stribeck - coulomb) * x / (0.25 * x * x + 0.75) ** 2


def combined_modulus(e1: float, e2: float, nu1: float, nu2: float) -> float:
    """Eq. 4: effective modulus of two joint materials, E = 1.82 E1 E2 / ((1-nu2^2) E1 + (1-nu1^2) E2)."""
    positive("e1", e1)
    positive("e2", e2)
    for name, nu in (("nu1", nu1), ("nu2", nu2)):
        if not 0.0 <= finite(name, nu) < 0.5:
            raise InputError(f"{name} (Poisson's ratio) must be in [0, 0.5), got {nu!r}")
    return 1.82 * e1 * e2 / ((1.0 - nu2 * nu2) * e1 + (1.0 - nu1 * nu1) * e2)


def contact_angle(normal_force: float, mu: float, joint: JointSpec) -> float:
    """Eq. 3: half contact angle alpha (rad) of the pin in its bore.

    alpha = asin( sqrt( 2.31 F / (E b sqrt(1+mu^2)) * (R'/R) / (R' - R) ) ),
    saturating at pi/2 when the load would wrap the pin beyond half its
    circumference (the formula's argument exceeds 1).
    """
    non_negative("normal_force", normal_force)
    non_negative("mu", mu)
    r_out, r_in = joint.outer_radius, joint.inner_radius
    s2 = (
        2.31 * normal_force / (joint.modulus * joint.length * math.sqrt(1.0 + mu * mu))
        * (r_out / r_in) / (r_out - r_in)
    )
    return math.asin(min(1.0, math.sqrt(s2)))


def contact_factor(alpha: float) -> float:
    """C_alpha of Eq. 2: 1 + 0.0477 k^2 + 0.5744 k^4 - 1.051 k^6 + 0.6982 k^8, k = sin(alpha)."""
    k2 = math.sin(finite("alpha", alpha)) ** 2
    return 1.0 + k2 * (0.0477 + k2 * (0.5744 + k2 * (-1.051 + k2 * 0.6982)))


def friction_term(normal_force: float, mu: float, joint: JointSpec) -> tuple[float, float]:
    """Eq. 2 with Eq. 3: (torque F R C_alpha mu / sqrt(1 + mu^2) in N m, alpha in rad)."""
    alpha = contact_angle(normal_force, mu, joint)
    torque = normal_force * joint.inner_radius * contact_factor(alpha) * mu / math.sqrt(1.0 + mu * mu)
    return torque, alpha


@dataclass(frozen=True)
class FrictionTerms:
    """Load-dependent terms of one joint, as the crane model consumes them."""

    normal_force: float  # N
    coulomb: float  # F_C, N m (dynamic mu)
    stribeck: float  # F_S, N m (static mu)
    contact_angle_static: float  # rad
    contact_angle_dynamic: float  # rad
    velocity_tolerance: float  # v_d, rad/s

    def torque(self, velocity: float) -> float:
        """Eq. 1 at ``velocity`` with these terms (same sign as the velocity)."""
        return brown_mcphee_torque(velocity, self.coulomb, self.stribeck, self.velocity_tolerance)


def joint_friction_terms(normal_force: float, joint: JointSpec) -> FrictionTerms:
    """Coulomb (dynamic mu) and Stribeck (static mu) terms of ``joint`` under ``normal_force``."""
    coulomb, alpha_dyn = friction_term(normal_force, joint.dynamic_mu, joint)
    stribeck, alpha_stat = friction_term(normal_force, joint.static_mu, joint)
    return FrictionTerms(
        normal_force=normal_force,
        coulomb=coulomb,
        stribeck=stribeck,
        contact_angle_static=alpha_stat,
        contact_angle_dynamic=alpha_dyn,
        velocity_tolerance=joint.velocity_tolerance,
    )


EXPLICIT_MAX_STEP = 1.0e-3  # s: Eq. 1 with v_d = 1e-3 rad/s is stable with explicit torques up to here
MAX_STEP = 5.0e-3  # s: from here to EXPLICIT_MAX_STEP the crane model holds stiction implicitly


@dataclass(frozen=True)
class FrictionEstimate:
    """The joints' friction at one tilt and HM (what twin/friction carries)."""

    tilt: float  # rad, within the crane's range
    hm_mass: float  # kg, at most a full ladle
    terms: tuple[FrictionTerms, ...]  # joints 1..4
    aux_rope_slack: bool  # the ladle would tip back on its own (F_Aux < 0, Eq. 8)
    clamped: bool  # the tilt asked for was outside the crane's range


class FrictionEstimator:
    """The joint-friction estimator: each joint's Eq. 1-4 terms from its normal force at the
    ladle's tilt and HM (Eq. 5-10). Used by friction_node and by the crane model running alone."""

    def __init__(self, plant: Plant, geometry: LadleGeometry | None = None) -> None:
        self.plant = plant
        self.loads = LoadModel(plant, geometry)

    def at(self, tilt: float, hm_mass: float) -> FrictionEstimate:
        crane = self.plant.crane
        clamped_tilt = min(max(finite("tilt", tilt), crane.min_tilt), crane.max_tilt)
        volume = min(non_negative("hm_mass", hm_mass) / self.plant.hm_density,
                     self.loads.geometry.full_volume)
        loads = self.loads.loads(clamped_tilt, volume)
        terms = tuple(joint_friction_terms(f, j)
                      for f, j in zip(loads.joint_normal_forces, self.plant.joints, strict=True))
        return FrictionEstimate(clamped_tilt, volume * self.plant.hm_density, terms, loads.aux_rope_slack,
                                clamped_tilt != tilt)


def check_time_step(time_step: float) -> float:
    """A physics step Eq. 1 can be integrated at (explicitly up to 1 ms, with the implicit stick
    phase up to 5 ms; larger steps chatter or were never validated). Raises ValueError."""
    if not (math.isfinite(time_step) and 0.0 < time_step <= MAX_STEP):
        raise InputError(f"time_step must be in (0, {MAX_STEP}] s, got {time_step!r}")
    return time_step


STATES_KEPT = 256  # crane states (or pour states) a PourStateFriction holds while it waits for the other
SAME_STAMP = 1e-6  # s: a pour state and a crane state this close answer each other (float stamps
# of epoch time resolve 0.24 us, so the two conversions of one header stamp may differ by that)


@dataclass(frozen=True)
class StampedFriction:
    """The friction estimate answering the crane's state stamped ``time`` (or why there is none)."""

    time: float  # s
    estimate: FrictionEstimate | None
    velocities: tuple[float, ...]  # rad/s of joints 1..4 at that state
    refused: str = ""  # the loads are outside the model (estimate None)


class PourStateFriction:
    """The friction estimator's hoist-mode rule: each pour state (the HM left at a crane state's
    tilt: the flow's answer to that state) is answered with the terms for that tilt and HM
    (Eq. 2-10), stamped as the state, with the joint velocities of the crane state of that
    stamp (what the torque is reported at). The crane model steps on from a state with them
    (:class:`~ladle_twin_ros.core.shadow_crane.ShadowCrane`). The two streams reach the node in
    no set order: each waits for the other, ``STATES_KEPT`` at most."""

    def __init__(self, estimator: FrictionEstimator) -> None:
        self.estimator = estimator
        self.states: deque[tuple[float, tuple[float, ...]]] = deque(maxlen=STATES_KEPT)  # (stamp, velocities)
        self.pours: deque[tuple[float, float, float]] = deque(maxlen=STATES_KEPT)  # (stamp, tilt, HM left)

    def add_state(self, time: float, velocities: Sequence[float]) -> list[StampedFriction]:
        self.states.append((time, tuple(velocities)))
        pour = next((p for p in self.pours if abs(p[0] - time) <= SAME_STAMP), None)
        return [] if pour is None else [self._answer(pour, self.states[-1][1])]

    def add_pour(self, time: float, tilt: float, hm_mass: float) -> list[StampedFriction]:
        pour = (time, tilt, hm_mass)
        state = next((v for t, v in reversed(self.states) if abs(t - time) <= SAME_STAMP), None)
        if state is None:
            self.pours.append(pour)
            return []
        return [self._answer(pour, state)]

    def _answer(self, pour: tuple[float, float, float], velocities: tuple[float, ...]) -> StampedFriction:
        if pour in self.pours:
            self.pours.remove(pour)
        time, tilt, hm_mass = pour
        return stamped_friction(self.estimator, time, tilt, hm_mass, velocities)


def stamped_friction(estimator: FrictionEstimator, time: float, tilt: float, hm_mass: float,
                     velocities: Sequence[float]) -> StampedFriction:
    """The estimate at ``tilt`` and ``hm_mass`` for the state stamped ``time``, or why none."""
    try:
        return StampedFriction(time, estimator.at(tilt, hm_mass), tuple(velocities))
    except InputError as exc:  # e.g. a tilt and HM no crane holds (a main hook pushing, Eq. 9)
        return StampedFriction(time, None, tuple(velocities), f"tilt {math.degrees(tilt):.1f} deg, HM "
                               f"{hm_mass / 1e3:.1f} t: {exc}")
