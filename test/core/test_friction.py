"""Eq. 1-4 against closed-form behaviour and the paper's Table 1."""

from __future__ import annotations

import math

import pytest

from ladle_twin_ros.core.friction import (
    FrictionEstimator,
    PourStateFriction,
    brown_mcphee_torque,
    combined_modulus,
    contact_angle,
    contact_factor,
    joint_friction_terms,
)
from ladle_twin_ros.core.kinematics import tilt_angle
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.core.plant import Plant

# Normal forces (kN) implied by Table 1's static-mu contact angles, joints 1..4.
TABLE1_FORCES_KN = {
    0: (2408.3, 2546.9, 35.7, 36.5),
    55: (1290.9, 1136.5, 678.6, 694.2),
    90: (822.4, 662.1, 33.8, 33.9),
}
TABLE1_STATIC_ANGLES_DEG = {
    0: (55.9, 6.64, 0.77, 10.9),
    55: (37.32, 4.43, 3.36, 55.59),
    90: (28.94, 3.38, 0.75, 10.51),
}


@pytest.mark.parametrize("tilt_deg", [0, 55, 90])
@pytest.mark.parametrize("joint_index", [0, 1, 2, 3])
def test_table1_static_contact_angles(plant: Plant, tilt_deg: int, joint_index: int) -> None:
    joint = plant.joints[joint_index]
    force = TABLE1_FORCES_KN[tilt_deg][joint_index] * 1e3
    alpha = math.degrees(contact_angle(force, joint.static_mu, joint))
    assert alpha == pytest.approx(TABLE1_STATIC_ANGLES_DEG[tilt_deg][joint_index], abs=0.05)


def test_torque_shape() -> None:
    fc, fs, vd = 100.0, 150.0, 1e-3
    assert brown_mcphee_torque(vd, fc, fs, vd) == pytest.approx(fs, rel=1e-3)
    assert brown_mcphee_torque(10 * vd, fc, fs, vd) == pytest.approx(fc, rel=0.01)
    assert brown_mcphee_torque(1e3 * vd, fc, fs, vd) == pytest.approx(fc, rel=1e-5)
    for v in (1e-5, 3e-4, 2e-3, 0.1):
        assert brown_mcphee_torque(-v, fc, fs, vd) == -brown_mcphee_torque(v, fc, fs, vd)
    assert brown_mcphee_torque(0.0, fc, fs, vd) == 0.0
    # continuous at 0: small velocities give small torques
    assert abs(brown_mcphee_torque(1e-9, fc, fs, vd)) < 1e-3
    # the peak is F_S (Stribeck) near v_d
    peak = max(brown_mcphee_torque(k * 1e-5, fc, fs, vd) for k in range(1, 1000))
    assert peak == pytest.approx(fs, rel=0.01)


def test_contact_factor_closed_form() -> None:
    assert contact_factor(0.0) == 1.0
    assert contact_factor(math.pi / 2) == pytest.approx(1 + 0.0477 + 0.5744 - 1.051 + 0.6982)


def test_eq2_coulomb_and_stribeck(plant: Plant) -> None:
    joint = plant.joints[0]
    terms = joint_friction_terms(1.0e6, joint)
    mu_s, mu_d = joint.static_mu, joint.dynamic_mu
    expected_fs = 1.0e6 * joint.inner_radius * contact_factor(terms.contact_angle_static) * mu_s / math.sqrt(1 + mu_s**2)
    expected_fc = 1.0e6 * joint.inner_radius * contact_factor(terms.contact_angle_dynamic) * mu_d / math.sqrt(1 + mu_d**2)
    assert terms.stribeck == pytest.approx(expected_fs)
    assert terms.coulomb == pytest.approx(expected_fc)
    assert terms.stribeck > terms.coulomb  # static mu > dynamic mu on joint 1
    # joints 2 and 3: equal static and dynamic mu -> F_C == F_S (paper Sect. 3.1)
    terms2 = joint_friction_terms(1.0e6, plant.joints[1])
    assert terms2.coulomb == pytest.approx(terms2.stribeck)


def test_combined_modulus_same_material() -> None:
    # Eq. 4 for two identical steels: 1.82 E / (2 (1 - nu^2))
    e, nu = 210e9, 0.3
    assert combined_modulus(e, e, nu, nu) == pytest.approx(1.82 * e / (2 * (1 - nu**2)))


def test_contact_angle_saturates_and_validates(plant: Plant) -> None:
    joint = plant.joints[0]
    assert contact_angle(1e12, 0.15, joint) == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="normal_force"):
        contact_angle(-1.0, 0.15, joint)
    with pytest.raises(ValueError, match="normal_force"):
        contact_angle(math.nan, 0.15, joint)
    with pytest.raises(ValueError, match="mu"):
        contact_angle(1.0, -0.1, joint)
    with pytest.raises(ValueError, match="nu1"):
        combined_modulus(1.0, 1.0, 0.7, 0.3)


def test_estimator_is_eq_5_10_then_eq_2_4_within_the_crane_range(plant: Plant) -> None:
    estimator = FrictionEstimator(plant)
    tilt, hm = math.radians(55.0), 300000.0
    estimate = estimator.at(tilt, hm)
    loads = LoadModel(plant).loads(tilt, hm / plant.hm_density)
    assert not estimate.clamped and estimate.tilt == tilt and estimate.hm_mass == pytest.approx(hm)
    assert estimate.terms == tuple(joint_friction_terms(f, j)
                                   for f, j in zip(loads.joint_normal_forces, plant.joints, strict=True))
    beyond = estimator.at(plant.crane.min_tilt - 0.2, hm)
    assert beyond.clamped and beyond.tilt == plant.crane.min_tilt
    overfull = estimator.at(0.0, 10 * hm)
    assert overfull.hm_mass == pytest.approx(estimator.loads.geometry.full_volume * plant.hm_density)


def test_tilt_is_trunnion_rotation_plus_main_hook_swing(plant: Plant) -> None:
    swing, rotation = plant.joints[0].name, plant.joints[1].name
    assert tilt_angle({swing: 0.05, rotation: 0.9, "other": 7.0}, plant) == pytest.approx(0.95)
    with pytest.raises(KeyError):
        tilt_angle({swing: 0.05}, plant)


def test_hoist_mode_answers_each_pour_state_with_its_crane_states_velocities(plant: Plant) -> None:
    """A pour state is answered with the terms at its tilt and HM, stamped as the crane state it
    answers, whichever of the two comes first; a state the loads cannot be of is refused, said."""
    estimator = FrictionEstimator(plant)
    answers = PourStateFriction(estimator)
    assert answers.add_state(10.0, [0.0, 0.01, 0.0, 0.0]) == []
    (first,) = answers.add_pour(10.0, 0.3, 200e3)  # after its state
    assert answers.add_pour(10.1, 0.31, 199e3) == []  # before its state
    (second,) = answers.add_state(10.1, [0.0, 0.02, 0.0, 0.0])
    assert (first.time, second.time) == (10.0, 10.1) and second.velocities == (0.0, 0.02, 0.0, 0.0)
    assert first.estimate == estimator.at(0.3, 200e3) and second.estimate == estimator.at(0.31, 199e3)
    assert answers.add_state(10.1, [0.0, 0.02, 0.0, 0.0]) == []  # answered once
    answers.add_state(10.2, [0.0] * 4)
    (refused,) = answers.add_pour(10.2, 0.3, -5.0)
    assert refused.estimate is None and "HM" in refused.refused


def test_a_pour_state_answers_its_crane_state_at_epoch_stamps(plant: Plant) -> None:
    """Live, stamps are Unix time: the float of one header stamp, converted twice on the way
    (crane -> flow -> friction node), can differ by a few tenths of a microsecond."""
    answers = PourStateFriction(FrictionEstimator(plant))
    t = 1.8e9 + 0.123456
    answers.add_state(t, [0.0] * 4)
    (answer,) = answers.add_pour(t + 2.4e-7, 0.3, 200e3)
    assert answer.estimate is not None and answer.time == pytest.approx(t, abs=1e-6)
