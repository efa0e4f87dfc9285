"""The twin's topic contract (ROS-free): every topic's name (relative to a crane's namespace)
and message type, the input messages' fields, the nodes, ROS name resolution, and the fields
of twin/pour and twin/charges.

Nodes use the relative names, so ``__ns:=/crane2`` moves a whole crane; bags hold the
resolved names, as ``ros2 bag record`` writes them (``/crane/load_cells``,
``/crane2/crane/load_cells``).
"""

from __future__ import annotations

import math
import re

from ladle_twin_ros.core.flow import FlowState
from ladle_twin_ros.core.shift import ChargeSummary
from ladle_twin_ros.core.validation import InputError

# inputs: the crane's PLC (plc_bridge_node) or a bag
HOIST_TOPIC = "crane/hoist_cmd"
CELLS_TOPIC = "crane/load_cells"
ANGLE_TOPIC = "crane/ladle_angle"
INPUT_TOPICS = (HOIST_TOPIC, CELLS_TOPIC, ANGLE_TOPIC)
# optional: the plant's ladle tracking names the ladle hooked (core/ladles.py), transient-local
LADLE_ID_TOPIC = "crane/ladle_id"
# a pouring target for pour_controller_node (optional), which then sends crane/hoist_cmd
POUR_TARGET_TOPIC = "crane/pour_target"
# the twin's outputs
JOINT_STATES_TOPIC = "twin/joint_states"  # crane_model_node
FRICTION_TOPIC = "twin/friction"  # friction_node
POUR_TOPIC = "twin/pour"  # flow_node
COMPARISON_TOPIC = "twin/weight_comparison"  # comparator_node
CHARGES_TOPIC = "twin/charges"  # comparator_node: one summary per finished charge
FLOW_ESTIMATE_TOPIC = "twin/flow_estimate"  # estimator_node (optional): c online, predictions
DIAGNOSTICS_TOPIC = "diagnostics"  # every node
DIAGNOSTICS_PREFIX = "ladle_twin/"  # a node's DiagnosticStatus is named ladle_twin/<node name>
# keys of its values that a replay's player reads (graph/reports.py)
REJECTED_KEY = "rejected."  # + a reason: bad samples dropped
RECEIVED_KEY = "received."  # + an input topic: samples heard
MATCHED_KEY = "matched."  # + a resolved input topic or /clock: writers its reader matches now
WRITERS_KEY = "writers."  # + an input topic: the most writers its reader matched at once
CLOCK_BACK_KEY = "clock_back"  # times the node's clock went back
CLOCK_TOPIC = "/clock"  # absolute: one clock per ROS domain, whatever a crane's namespace
OUTPUT_TOPICS = (POUR_TOPIC, COMPARISON_TOPIC, CHARGES_TOPIC, JOINT_STATES_TOPIC, FRICTION_TOPIC,
                 FLOW_ESTIMATE_TOPIC, DIAGNOSTICS_TOPIC)
MESSAGE_TYPES: dict[str, str] = {
    HOIST_TOPIC: "ladle_twin_msgs/msg/HoistCommand",
    CELLS_TOPIC: "ladle_twin_msgs/msg/LoadCells",
    ANGLE_TOPIC: "ladle_twin_msgs/msg/LadleAngle",
    LADLE_ID_TOPIC: "ladle_twin_msgs/msg/LadleIdentity",
    JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    FRICTION_TOPIC: "ladle_twin_msgs/msg/JointFriction",
    POUR_TOPIC: "ladle_twin_msgs/msg/PourState",
    COMPARISON_TOPIC: "ladle_twin_msgs/msg/WeightComparison",
    CHARGES_TOPIC: "ladle_twin_msgs/msg/ChargeSummary",
    FLOW_ESTIMATE_TOPIC: "ladle_twin_msgs/msg/FlowEstimate",
    POUR_TARGET_TOPIC: "ladle_twin_msgs/msg/PourTarget",
    DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
}
# what a viewer needs to draw the crane (crane_model_node, as robot_state_publisher would):
# the links' poses from the joint states, the fixed joints and a root frame, the URDF
TF_TOPIC = "tf"
TF_STATIC_TOPIC = "tf_static"  # transient-local
ROBOT_DESCRIPTION_TOPIC = "robot_description"  # transient-local
WORLD_FRAME = "world"  # the root of the twin's TF tree; the crane's bridge is fixed at its origin
VIEW_TYPES: dict[str, str] = {
    TF_TOPIC: "tf2_msgs/msg/TFMessage",
    TF_STATIC_TOPIC: "tf2_msgs/msg/TFMessage",
    ROBOT_DESCRIPTION_TOPIC: "std_msgs/msg/String",
}
LATCHED_TOPICS = (TF_STATIC_TOPIC, ROBOT_DESCRIPTION_TOPIC)
# the twin's four nodes (ladle-twin run/replay, launch/twin.launch.py), and the plant-facing ones
CRANE_MODEL_NODE, FRICTION_NODE, FLOW_NODE, COMPARATOR_NODE = (
    "crane_model_node", "friction_node", "flow_node", "comparator_node")
PLC_BRIDGE_NODE, HMI_SERVER_NODE, FOXGLOVE_NODE = "plc_bridge_node", "hmi_server_node", "foxglove_node"
HISTORY_NODE = "history_node"  # started with --history: twin/charges -> the charge history
TWIN_NODES = (CRANE_MODEL_NODE, FRICTION_NODE, FLOW_NODE, COMPARATOR_NODE)
PLANT_NODES = (PLC_BRIDGE_NODE, HMI_SERVER_NODE, FOXGLOVE_NODE)
ESTIMATOR_NODE = "estimator_node"  # started with --estimate-c
POUR_CONTROLLER_NODE = "pour_controller_node"  # started with --pour-control
# the contract's fields of each input message (header aside): what a bag's definition must have
INPUT_FIELDS: dict[str, tuple[str, ...]] = {
    HOIST_TOPIC: ("main_hoist_rpm", "aux_hoist_rpm", "main_trolley_speed", "aux_trolley_speed"),
    CELLS_TOPIC: ("main_hoist_kg", "aux_hoist_kg"),
    ANGLE_TOPIC: ("angle", "source"),
}
# their numbers (the angle's ``source`` is a string)
NUMERIC_FIELDS = {topic: tuple(f for f in fields if f != "source") for topic, fields in INPUT_FIELDS.items()}
LADLE_ID_FIELDS = ("ladle_id", "heat_id")  # strings; the heat may be empty

# rcl's rules for a name token: a letter or '_' first, then letters, digits, '_'
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def normalize_namespace(namespace: str) -> str:
    """``''`` or ``'/'`` -> ``'/'``; ``'crane2'``, ``'/crane2/'`` -> ``'/crane2'``.

    Raises ValueError for a namespace ROS would refuse (a node started with it would die).
    """
    tokens = namespace.strip().strip("/").split("/") if namespace.strip("/ ") else []
    for token in tokens:
        if not _TOKEN.fullmatch(token) or "__" in token:
            raise InputError(f"namespace {namespace!r} is not a valid ROS namespace: each part must be "
                             "letters, digits and single underscores, not starting with a digit")
    return "/" + "/".join(tokens)


def resolve_topic(name: str, namespace: str = "") -> str:
    """The fully qualified name of ``name`` in ``namespace`` (absolute names stay as they are)."""
    if name.startswith("/"):
        return name
    ns = normalize_namespace(namespace)
    return f"{'' if ns == '/' else ns}/{name}"


def pour_state_fields(state: FlowState, initial_mass: float, c: float,
                      density: float) -> dict[str, float | bool]:
    """twin/pour's fields (ladle_twin_msgs/PourState but the header) for a flow state, in SI units;
    the live flow node and the offline recorder both send these."""
    return {
        "tilt_angle": state.tilt,
        "volume_above_lip": state.volume_above_lip,
        # no surface left (tilted past the last liquid): the head is unbounded, sent as 0
        "head": state.head if math.isfinite(state.head) else 0.0,
        "lip_chord": state.chord,
        "flow_rate": state.flow_rate,
        "mass_flow_rate": state.flow_rate * density,
        "poured_mass": state.poured_volume * density,
        "remaining_mass": state.volume * density,
        "initial_mass": initial_mass,
        "flow_resistance_coefficient": c,
        "pouring": state.flow_rate > 0.0,
    }


SummaryValues = dict[str, float | int | bool | str]


def charge_summary_fields(summary: ChargeSummary) -> tuple[SummaryValues, dict[str, float]]:
    """twin/charges' fields (ladle_twin_msgs/ChargeSummary but the header) for a summary: the
    values, and the stamps in s (NaN: none, sent as 0); the comparator and the offline recorder
    both send these."""
    s = summary
    values: SummaryValues = {
        "charge_id": s.charge_id,
        "end_reason": s.end_reason,
        "initial_mass": s.initial_hm_mass,
        "poured_mass": s.poured_hm_mass,
        "mean_error_percent": s.mean_error_percent,
        "mean_error_percent_first75": s.mean_error_percent_first75,
        "sample_count": s.sample_count,
        "flow_resistance_coefficient": s.c,
        "optimum_flow_resistance_coefficient": s.optimum_c,
        "longest_input_gap": s.longest_input_gap,
        "incomplete": s.incomplete,
        "inputs_missing": s.inputs_missing,
        "node_restarted": s.restarted,
        "joined_mid_charge": s.joined,
        "ladle_id": s.ladle_id,
        "heat_id": s.heat_id,
    }
    return values, {"start": s.start, "end": s.end, "pour_start": s.pour_start}


def diagnostics_name(node: str) -> str:
    """The name of ``node``'s DiagnosticStatus on /diagnostics."""
    return DIAGNOSTICS_PREFIX + node
