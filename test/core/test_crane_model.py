"""PyBullet crane model (real PyBullet, DIRECT mode, 1 ms steps)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand
from ladle_twin_ros.core.crane_urdf import AUX_HOIST, AUX_TROLLEY, MAIN_HOIST, crane_urdf
from ladle_twin_ros.core.kinematics import commands_from_tilt
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.resources import share_dir


def _drive(model: CraneModel, plant: Plant, t: np.ndarray, tilt: np.ndarray,
           hm: np.ndarray | None = None) -> tuple[list[float], list[float]]:
    """Play the tilt's held commands; return the model's tilt and loop error after each interval."""
    cmd = commands_from_tilt(t, tilt, plant)
    tilts, errors = [], []
    for k in range(t.size - 1):
        model.set_command(DriveCommand(cmd.main_hoist_rpm[k], cmd.aux_hoist_rpm[k],
                                       cmd.main_trolley_speed[k], cmd.aux_trolley_speed[k]))
        if hm is not None:
            model.set_hm_mass(float(hm[k]))
        model.update_friction_from_loads()
        model.run_for(float(t[k + 1] - t[k]))
        s = model.state()
        tilts.append(s.tilt)
        errors.append(s.loop_error)
    return tilts, errors


def _geometric_tilt(model: CraneModel, plant: Plant) -> float:
    """Closed-chain tilt with vertical hooks from the rope lengths: acos(-dZ / L) - beta."""
    s = model.state()
    q = dict(zip(s.joint_names, s.position, strict=True))
    crane, lad = plant.crane, plant.ladle
    z_trunnion = crane.boom_height - q[MAIN_HOIST] - crane.main_hook_length
    z_pin = crane.boom_height - q[AUX_HOIST] - crane.aux_hook_length
    return math.acos(-(z_pin - z_trunnion) / lad.aux_pin_distance) - lad.aux_pin_angle


def test_shipped_urdf_is_generated(plant: Plant) -> None:
    assert (share_dir() / "urdf" / "ladle_crane.urdf").read_text() == crane_urdf(plant)


# 1 ms: explicit Eq. 1 torques; 5 ms: the implicit stick phase.
STEPS = pytest.mark.parametrize("time_step", [1e-3, 5e-3])


@STEPS
def test_tilt_follows_command_and_settles_at_geometry(plant: Plant, time_step: float) -> None:
    t = np.arange(0.0, 62.0, 0.5)
    tilt = np.radians(np.interp(t, [0, 5, 55], [0, 0, 35]))
    with CraneModel(plant, time_step=time_step) as model:
        got, errors = _drive(model, plant, t, tilt)
        rms = math.degrees(math.sqrt(np.mean((np.array(got) - tilt[1:]) ** 2)))
        assert rms < 1.0
        model.set_command(DriveCommand())  # hoists stopped
        model.run_for(3.0)
        assert abs(math.degrees(model.tilt() - _geometric_tilt(model, plant))) < 0.2
        assert max(errors) < 1e-3


@STEPS
def test_loop_closes_through_full_tilt_while_emptying(plant: Plant, time_step: float) -> None:
    t = np.arange(0.0, 61.0, 0.5)
    tilt = np.radians(np.interp(t, [0, 60], [0, 100]))
    hm = np.interp(t, [0, 60], [plant.hm_mass, 0.0])
    with CraneModel(plant, time_step=time_step) as model:
        got, errors = _drive(model, plant, t, tilt, hm)
    assert max(errors) < 1e-3
    assert math.degrees(got[-1]) == pytest.approx(100.0, abs=1.0)


def _swing_rms(plant: Plant, friction: bool, time_step: float) -> float:
    with CraneModel(plant, friction=friction, time_step=time_step) as model:
        kick = DriveCommand(main_trolley_speed=0.5, aux_trolley_speed=0.5)
        model.set_command(kick)
        model.run_for(1.0)
        model.set_command(DriveCommand())
        model.run_for(5.0)
        hook = model.joint_names.index(plant.joints[0].name)
        swing = []
        for _ in range(100):
            model.run_for(0.1)
            swing.append(model.state().position[hook])
    return float(np.sqrt(np.mean(np.square(np.array(swing) - np.mean(swing)))))


@STEPS
def test_friction_damps_the_hook_swing(plant: Plant, time_step: float) -> None:
    free = _swing_rms(plant, friction=False, time_step=time_step)
    damped = _swing_rms(plant, friction=True, time_step=time_step)
    assert free > 1e-3  # the kick makes the hooks swing (rad)
    assert damped < 0.2 * free


@STEPS
def test_stiction_holds_the_ladle(plant: Plant, time_step: float) -> None:
    t = np.arange(0.0, 31.0, 0.5)
    tilt = np.radians(np.interp(t, [0, 30], [0, 40]))
    with CraneModel(plant, hm_mass=150000.0, time_step=time_step) as model:
        _drive(model, plant, t, tilt)
        model.set_command(DriveCommand())
        model.run_for(2.0)
        start = model.tilt()
        model.run_for(10.0)
        assert abs(math.degrees(model.tilt() - start)) < 0.01
        # no chatter: the friction torques do not flip between +-F_S from step to step
        efforts = []
        for _ in range(200):
            model.step()
            efforts.append(model.state().effort[4:])
        jumps = np.abs(np.diff(np.array(efforts), axis=0)).max(axis=0)
        stribeck = np.array([t.stribeck for t in model.state().friction_terms])
        assert np.all(jumps < 0.05 * stribeck), (jumps, stribeck)


def test_bad_commands(plant: Plant) -> None:
    with CraneModel(plant) as model:
        good = DriveCommand(aux_hoist_rpm=5.0, aux_trolley_speed=0.01)
        assert model.set_command(good).accepted
        result = model.set_command(DriveCommand(aux_hoist_rpm=math.nan))
        assert not result.accepted and "non-finite" in result.reason
        assert model.command == good
        result = model.set_command(DriveCommand(aux_hoist_rpm=1e6, main_trolley_speed=-9.0))
        assert result.accepted and set(result.clamped) == {"aux_hoist_rpm", "main_trolley_speed"}
        assert model.command.aux_hoist_rpm == plant.crane.max_hoist_rpm
        assert model.command.main_trolley_speed == -plant.crane.max_trolley_speed
        with pytest.raises(ValueError, match="hm_mass"):
            model.set_hm_mass(-1.0)
        with pytest.raises(ValueError, match="terms"):
            model.set_friction_terms([])
    with pytest.raises(ValueError, match="time_step"):
        CraneModel(plant, time_step=0.02)


def test_joint_names_are_the_contract(plant: Plant) -> None:
    with CraneModel(plant) as model:
        names = model.joint_names
    assert names[:4] == ("main_trolley", "main_hoist", AUX_TROLLEY, AUX_HOIST)
    assert names[4:] == tuple(j.name for j in plant.joints)


@STEPS
def test_the_stepped_friction_torques_are_eq_1(plant: Plant, time_step: float) -> None:
    """CraneModel.step writes Eq. 1 out by hand for speed: each joint's torque it applied is
    -friction.brown_mcphee_torque at the joint's velocity when the step began (at 5 ms: for the
    joints outside the stick band, where a velocity motor holds the others)."""
    from ladle_twin_ros.core.friction import brown_mcphee_torque

    t = np.arange(0.0, 12.0, 0.5)
    tilt = np.radians(np.interp(t, [0, 2, 12], [0, 0, 20]))
    with CraneModel(plant, time_step=time_step) as model:
        _drive(model, plant, t, tilt)
        checked = 0
        for _ in range(20):
            before = model.state().velocity[4:]
            model.step(1)
            after = model.state()
            for v, torque, terms in zip(before, after.effort[4:], after.friction_terms, strict=True):
                if time_step > 1e-3 and abs(v) < terms.velocity_tolerance:
                    continue
                expected = -brown_mcphee_torque(v, terms.coulomb, terms.stribeck, terms.velocity_tolerance)
                assert torque == pytest.approx(expected, rel=1e-12, abs=1e-9)
                checked += 1
        assert checked > 20


@pytest.mark.parametrize("deg", [30.0, 62.0, 86.0])
def test_a_crane_built_tilted_holds_there_and_pours_on(plant: Plant, deg: float) -> None:
    """A crane taking a ladle over mid-pour (built at its tilt, holding the HM left): its loop is
    closed as built, it holds the tilt when the drives stand, and follows the pour's commands on
    from there as a crane that tilted there from upright does."""
    hm = plant.hm_mass * (1.0 - deg / 100.0)
    with CraneModel(plant, time_step=5e-3, hm_mass=hm, tilt=math.radians(deg)) as model:
        assert model.state().loop_error < 1e-6 and math.degrees(model.tilt()) == pytest.approx(deg, abs=1e-6)
        model.update_friction_from_loads()
        model.run_for(2.0)
        assert math.degrees(model.tilt()) == pytest.approx(deg, abs=0.2)
        assert model.state().loop_error < 1e-3
        t = np.arange(0.0, 10.5, 0.5)
        on = np.radians(np.minimum(deg + 0.5 * t, 95.0))
        got, errors = _drive(model, plant, t, on)
        assert math.degrees(float(np.max(np.abs(np.array(got) - on[1:])))) < 1.0 and max(errors) < 1e-3
    with pytest.raises(InputError, match="outside the model's range"):
        CraneModel(plant, tilt=math.radians(130.0))
