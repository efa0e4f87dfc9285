"""Eq. 5-10 against closed forms and an independent world-frame moment balance."""

from __future__ import annotations

import math

import pytest

from ladle_twin_ros.core.ladle_geometry import LadleGeometry
from ladle_twin_ros.core.loads import LoadModel
from ladle_twin_ros.core.plant import Plant


def test_upright_full_ladle(plant: Plant, geometry: LadleGeometry) -> None:
    v0 = plant.hm_mass / plant.hm_density
    loads = LoadModel(plant, geometry).loads(0.0, v0)
    g = plant.gravity
    assert loads.liquid_com_x == 0.0
    assert loads.aux_hook_force == pytest.approx(0.0, abs=1e-6)
    per_hook = g * (plant.ladle.empty_mass + plant.hm_mass) / 2
    assert loads.main_hook_force == pytest.approx(per_hook)
    assert loads.boom_force == pytest.approx(per_hook + g * plant.crane.main_hook_mass / 2)
    _f1, _f2, f3, f4 = loads.joint_normal_forces
    assert f3 == pytest.approx(0.0, abs=1e-6) and f4 == pytest.approx(g * plant.crane.aux_hook_mass)


@pytest.mark.parametrize("deg", [10.0, 35.0, 55.0, 80.0])
def test_moment_balance_in_world_frame(plant: Plant, geometry: LadleGeometry, deg: float) -> None:
    """F_aux L sin(theta + beta) equals the weight moment computed from world positions."""
    th = math.radians(deg)
    v = min(plant.hm_mass / plant.hm_density, geometry.capacity_below_lip(th))
    loads = LoadModel(plant, geometry).loads(th, v)
    liquid = geometry.liquid(th, v)
    lad = plant.ladle

    def world_x(x: float, z: float) -> float:
        return math.cos(th) * x + math.sin(th) * (z - lad.trunnion_height)

    weight_moment = -plant.gravity * (
        plant.hm_density * v * world_x(liquid.com_x, liquid.com_z)
        + lad.empty_mass * world_x(0.0, lad.empty_com_height)
    )
    # the aux pin sits at L from the trunnion, beta from the downward vertical, away from the lip
    pin_x = world_x(-lad.aux_pin_distance * math.sin(lad.aux_pin_angle),
                    lad.trunnion_height - lad.aux_pin_distance * math.cos(lad.aux_pin_angle))
    assert loads.aux_hook_force * (-pin_x) == pytest.approx(weight_moment, rel=1e-9)
    # vertical balance: two main hooks plus the aux hook carry ladle and HM
    total = plant.gravity * (lad.empty_mass + plant.hm_density * v)
    assert 2 * loads.main_hook_force + loads.aux_hook_force == pytest.approx(total)


def test_back_tilt_slackens_aux_rope(plant: Plant, geometry: LadleGeometry) -> None:
    loads = LoadModel(plant, geometry).loads(math.radians(-5.0), 40.0)
    assert loads.aux_rope_slack
    _f1, f2, f3, f4 = loads.joint_normal_forces
    assert f3 == 0.0
    assert f4 == pytest.approx(plant.gravity * plant.crane.aux_hook_mass)
    assert 2 * f2 == pytest.approx(plant.gravity * (plant.ladle.empty_mass + 40.0 * plant.hm_density))


def test_bad_input(plant: Plant, geometry: LadleGeometry) -> None:
    model = LoadModel(plant, geometry)
    with pytest.raises(ValueError, match="hm_volume"):
        model.loads(0.1, -1.0)
    with pytest.raises(ValueError, match="tilt"):
        model.loads(math.nan, 1.0)
    with pytest.raises(ValueError, match="outside the model's range"):
        model.loads(math.radians(170.0), 1.0)


@pytest.mark.parametrize("hm_mass", [330e3, 150e3, 20e3, 0.0])
def test_the_aux_hooks_load_tells_the_tilt(plant: Plant, geometry: LadleGeometry, hm_mass: float) -> None:
    """Eq. 8 inverted: the tilt at which the ladle hangs a given load on the aux hook is the tilt
    that load came from, over the pouring range and at any HM; no pull is upright, a pull no
    tilt gives is None."""
    model = LoadModel(plant, geometry)
    volume = hm_mass / plant.hm_density
    for deg in (1.0, 5.0, 17.0, 45.0, 70.0, 88.0):
        pull = model.loads(math.radians(deg), volume).aux_hook_force / plant.gravity
        assert math.degrees(model.tilt_for_aux_load(volume, pull) or math.nan) == pytest.approx(deg, abs=1e-6)
    assert model.tilt_for_aux_load(volume, 0.0) == 0.0 and model.tilt_for_aux_load(volume, -500.0) == 0.0
    assert model.tilt_for_aux_load(volume, 1e7) is None
