"""The nodes' parameter set (ladle_twin_ros.params): the shipped file, and the one-line errors
a wrong --params file gets before any node starts."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import pytest
import yaml

from ladle_twin_ros.core.validation import InputError
from ladle_twin_ros.params import (
    DEFAULTS,
    FOLLOWS,
    FlowParams,
    NodeParams,
    TwinParams,
    load_twin_params,
    node_params,
    twin_params_from_dict,
)
from ladle_twin_ros.resources import config_path


def _shipped() -> dict[str, Any]:
    tree: dict[str, Any] = yaml.safe_load(config_path("twin.yaml").read_text())
    return tree


def test_shipped_file_holds_every_parameter_at_its_default() -> None:
    assert load_twin_params(config_path("twin.yaml")) == TwinParams() == DEFAULTS
    common = {f.name for f in fields(NodeParams)} - {"plant_file", "stale_timeout"}
    derived: dict[str, set[str]] = {}  # flow_node's unless set
    for (node, name) in FOLLOWS:
        derived.setdefault(node, set()).add(name)
    for f in fields(TwinParams):
        listed = set(_shipped()[f.name]["ros__parameters"])
        expected = {g.name for g in fields(getattr(DEFAULTS, f.name))} - common - derived.get(f.name, set())
        assert listed == expected, f.name


@pytest.mark.parametrize(("node", "values", "message"), [
    ("flow_node", {"integraton_step": 0.01},
     r"flow_node has no parameter 'integraton_step' \(it has: .*integration_step"),
    ("flow_node", {"integration_step": 1}, r"flow_node: integration_step must be a float \(e.g. 5.0\), got 1"),
    ("flow_node", {"integration_step": 0.5}, r"integration_step must be in \(0, 0.1\]"),
    ("flow_node", {"publish_every": 0}, r"publish_every must be >= 1"),
    ("flow_node", {"publish_every": 2.0}, r"publish_every must be an int"),
    ("flow_node", {"mode": "video"}, r"mode must be 'angle' or 'hoist'"),
    ("flow_node", {"flow_resistance_coefficient": 1.5}, r"flow_resistance_coefficient must be in \(0, 1\]"),
    ("flow_node", {"weigh_window": 0.0}, r"weigh_window must be > 0"),
    ("crane_model_node", {"time_step": 0.1}, r"time_step must be in"),
    ("crane_model_node", {"command_latency": -0.1}, r"command_latency must be >= 0"),
    ("friction_node", {"stale_timeout": float("nan")}, r"stale_timeout must be > 0"),
])
def test_wrong_values_are_named_in_one_line(node: str, values: dict[str, Any], message: str) -> None:
    tree = _shipped()
    tree[node]["ros__parameters"].update(values)
    with pytest.raises(ValueError, match=message) as info:
        twin_params_from_dict(tree, "custom.yaml")
    assert str(info.value).startswith("custom.yaml: ") and "\n" not in str(info.value)


def test_wrong_file_shapes() -> None:
    with pytest.raises(ValueError, match="no twin node 'flow'"):
        twin_params_from_dict({"flow": {"ros__parameters": {}}})
    with pytest.raises(ValueError, match="flow_node must hold a 'ros__parameters:' mapping"):
        twin_params_from_dict({"flow_node": {"mode": "angle"}})
    # a partial file is the defaults for the rest; ROS's own parameters pass
    partial = {"flow_node": {"ros__parameters": {"publish_every": 5, "use_sim_time": True}}}
    params = twin_params_from_dict(partial)
    assert params.flow_node.publish_every == 5 and params.crane_model_node == DEFAULTS.crane_model_node


def test_changes_and_the_overrides_they_give_the_nodes() -> None:
    params = DEFAULTS.with_values("flow_node", mode="hoist", integration_step=0.005)
    assert params.flow_node.publish_period == pytest.approx(0.05)
    assert params.overrides() == {"flow_node": {"mode": "hoist", "integration_step": "0.005"},
                                  "crane_model_node": {"mode": "hoist"}, "friction_node": {"mode": "hoist"}}
    assert DEFAULTS.overrides() == {}
    with pytest.raises(ValueError, match="flow_node: integration_step must be in"):
        DEFAULTS.with_values("flow_node", integration_step=1.0)
    assert FlowParams().coefficient(0.32) == 0.32
    assert FlowParams(flow_resistance_coefficient=0.4).coefficient(0.32) == 0.4
    with pytest.raises(ValueError, match="crane_model_node has no parameter 'c'"):
        node_params(type(DEFAULTS.crane_model_node), {"c": 0.3}, "crane_model_node")


def test_the_estimator_weighs_with_the_flows_window_and_takes_a_bool() -> None:
    same = {"flow_node": {"ros__parameters": {"weigh_window": 4.0}},
            "estimator_node": {"ros__parameters": {"weigh_window": 4.0, "estimate_tilt_offset": True}}}
    params = twin_params_from_dict(same)
    assert params.estimator_node.estimate_tilt_offset is True
    assert params.overrides()["estimator_node"]["estimate_tilt_offset"] == "true"
    with pytest.raises(InputError, match="must be flow_node's"):
        twin_params_from_dict({"estimator_node": {"ros__parameters": {"weigh_window": 4.0}}})
    with pytest.raises(InputError, match="crane_model_node's mode .* must be flow_node's"):
        twin_params_from_dict({"crane_model_node": {"ros__parameters": {"mode": "hoist"}}})
    flow_only = twin_params_from_dict({"flow_node": {"ros__parameters": {"weigh_window": 3.0, "mode": "hoist"}}})
    for node, name in FOLLOWS:  # taken from the flow's
        assert getattr(getattr(flow_only, node), name) == getattr(flow_only.flow_node, name)
    assert flow_only.overrides()["estimator_node"]["weigh_window"] == "3.0"
    assert flow_only.overrides()["crane_model_node"] == {"weigh_window": "3.0", "mode": "hoist"}
    with pytest.raises(InputError, match="true or false"):
        twin_params_from_dict({"estimator_node": {"ros__parameters": {"estimate_tilt_offset": "yes"}}})
