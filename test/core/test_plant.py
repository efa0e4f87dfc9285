"""The reference plant loads, carries the paper's values, and bad configs fail clearly."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from ladle_twin_ros.core.plant import ChargeLimits, Plant, plant_from_dict
from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.resources import config_path


def _tree() -> dict[str, Any]:
    tree: dict[str, Any] = yaml.safe_load(Path(config_path("reference_plant.yaml")).read_text())
    return tree


def test_paper_values(plant: Plant) -> None:
    assert plant.hm_density == 6900.0 and plant.gravity == 9.8
    assert plant.ladle.empty_mass == 138600.0
    assert plant.ladle.aux_pin_distance == pytest.approx(3.673)
    assert plant.ladle.aux_pin_angle == pytest.approx(math.radians(52.0))
    assert [j.inner_radius for j in plant.joints] == pytest.approx([0.13335, 0.381, 0.1145, 0.1015])
    assert plant.hm_mass == 331500.0
    assert "ladle.interior" in plant.assumed
    # rope speed = rpm / 60 * pi * D / reeving
    assert plant.crane.rope_speed(60.0) == pytest.approx(math.pi / 4)
    assert plant.crane.drum_rpm(plant.crane.rope_speed(37.0)) == pytest.approx(37.0)


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("ladle", "empty_mass"), -1.0, "ladle.empty_mass"),
        (("physics", "hm_density"), "dense", "physics.hm_density"),
        (("joints", "static_mu"), [0.1, 0.2], "differ in length"),
        (("ladle", "interior", "depth"), float("nan"), "ladle.depth"),
    ],
)
def test_bad_config(path: tuple[str, ...], value: object, match: str) -> None:
    tree = copy.deepcopy(_tree())
    node = tree
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ValueError, match=match):
        plant_from_dict(tree)


def test_missing_key() -> None:
    tree = _tree()
    del tree["crane"]["reeving"]
    with pytest.raises(ValueError, match="crane.reeving"):
        plant_from_dict(tree)


def test_charge_lifecycle_thresholds() -> None:
    """The optional charges: section: what it gives, in the file's units; the rest the defaults."""
    tree = _tree()
    assert plant_from_dict(tree).charge_limits == ChargeLimits()  # the shipped file holds the defaults
    tree["charges"] = {"upright_tilt_deg": 3.0, "max_input_gap": 20.0}
    limits = plant_from_dict(tree).charge_limits
    assert limits.upright_tilt == pytest.approx(math.radians(3.0)) and limits.max_gap == 20.0
    assert limits.pour_drop == ChargeLimits().pour_drop
    del tree["charges"]
    assert plant_from_dict(tree).charge_limits == ChargeLimits()
    for section, match in (({"upright": 3.0}, "charges has no key 'upright'"),
                           ({"ladle_present": 1.5}, "charges: ladle_present must be < 1"),
                           ({"pour_drop": "some"}, "'charges.pour_drop' must be a number"), ([1], "must be a mapping")):
        tree["charges"] = section
        with pytest.raises(InputError, match=match):
            plant_from_dict(tree)
