"""What the twin shows in Foxglove: the channels' schemas (ROS 2 message definitions, so
Foxglove decodes the CDR bytes itself) and the layout shipped as config/foxglove_layout.json
(tilt, flow, poured vs measured mass, joint friction, the charge number and the last charge's
summary)."""

from __future__ import annotations

import json

import foxglove.layouts as fl

from ladle_twin_ros.io.bag import typestore
from ladle_twin_ros.topics import (
    ANGLE_TOPIC,
    CHARGES_TOPIC,
    COMPARATOR_NODE,
    COMPARISON_TOPIC,
    DIAGNOSTICS_TOPIC,
    FLOW_ESTIMATE_TOPIC,
    FRICTION_TOPIC,
    POUR_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    diagnostics_name,
)


def message_definition(typename: str) -> bytes:
    """The concatenated ``ros2msg`` definition (the message, then its dependencies)."""
    text, _ = typestore().generate_msgdef(typename, ros_version=2)
    return text.encode("utf-8")


def _path(topic: str, field: str) -> str:
    """A message path of a topic as served without a namespace (``/twin/pour.tilt_angle``)."""
    return f"/{topic}.{field}"


def _plot(title: str, series: list[tuple[str, str]]) -> fl.SplitItem:
    return fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label) for path, label in series], show_legend=True)))


def twin_layout() -> str:
    """The Foxglove layout (JSON), for the topics as served without a namespace."""
    joints = ("joint 1", "joint 2", "joint 3", "joint 4")
    comparator_status = _path(DIAGNOSTICS_TOPIC, f'status[:]{{name=="{diagnostics_name(COMPARATOR_NODE)}"}}')
    estimate = FLOW_ESTIMATE_TOPIC
    layout = fl.Layout(content=fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
            # the crane from its URDF on /robot_description, posed by /tf (crane_model_node)
            fl.SplitItem(content=fl.ThreeDeePanel(title="Crane (twin)", config=fl.ThreeDeeConfig(
                fixed_frame="world", follow_tf="ladle",
                topics={"/" + ROBOT_DESCRIPTION_TOPIC: fl.BaseRendererUrdfTopicSettings(visible=True)}))),
            _plot("Ladle tilt (rad)", [(_path(POUR_TOPIC, "tilt_angle"), "twin (flow input)"),
                                       (_path(ANGLE_TOPIC, "angle"), "measured")]),
            _plot("Pouring flow (kg/s)", [(_path(POUR_TOPIC, "mass_flow_rate"), "twin")]),
        ])),
        fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
            _plot("Hot metal in the ladle (kg)", [
                (_path(COMPARISON_TOPIC, "measured_hm_mass"), "measured (load cells)"),
                (_path(COMPARISON_TOPIC, "simulated_hm_mass"), "twin"),
                (_path(POUR_TOPIC, "poured_mass"), "poured (twin)")]),
            _plot("Joint friction torque (N·m)", [(_path(FRICTION_TOPIC, f"torque[{k}]"), name)
                                                  for k, name in enumerate(joints)]),
        ])),
        # with --estimate-c: c online and what the estimator predicts (estimator_node)
        fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
            _plot("c estimated online", [(_path(estimate, "flow_resistance_coefficient"), "c"),
                                         (_path(estimate, "flow_resistance_coefficient_sigma"), "sigma")]),
            _plot("Hot metal predicted (kg)", [(_path(estimate, "remaining_mass"), "held (estimate)"),
                                               (_path(estimate, "remaining_mass_in_30s"), "30 s on"),
                                               (_path(estimate, "final_poured_mass_if_stopped"),
                                                "poured in all if the tilt stopped")]),
        ])),
        fl.SplitItem(content=fl.SplitContainer(direction="row", items=[
            _plot("Charge of the day", [(_path(POUR_TOPIC, "charge_id"), "on the hooks (twin/pour)"),
                                        (_path(CHARGES_TOPIC, "charge_id"), "finished (twin/charges)")]),
            fl.SplitItem(content=fl.RawMessagesPanel(
                title="Last charge (twin/charges)",
                config=fl.RawMessagesConfig(topic_path="/" + CHARGES_TOPIC, default_expanded=True))),
            # charge_phase, last_charge, charges_finished: the comparator's own report
            fl.SplitItem(content=fl.RawMessagesPanel(
                title="Charge state (comparator_node)",
                config=fl.RawMessagesConfig(topic_path=comparator_status, default_expanded=True))),
        ])),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"
