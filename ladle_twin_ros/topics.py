"""The twin's input topics (relative to a crane's namespace), ROS name resolution, and the
fields of its twin/pour messages.

Nodes use the relative names, so ``__ns:=/crane2`` moves a whole crane; bags hold the
resolved names, as ``ros2 bag record`` writes them (``/crane/load_cells``,
``/crane2/crane/load_cells``).
"""

from __future__ import annotations

import math
import re

from ladle_twin_ros.core.flow import FlowState

HOIST_TOPIC = "crane/hoist_cmd"
CELLS_TOPIC = "crane/load_cells"
ANGLE_TOPIC = "crane/ladle_angle"
INPUT_TOPICS = (HOIST_TOPIC, CELLS_TOPIC, ANGLE_TOPIC)
# the contract's fields of each input message (header aside): what a bag's definition must have
INPUT_FIELDS: dict[str, tuple[str, ...]] = {
    HOIST_TOPIC: ("main_hoist_rpm", "aux_hoist_rpm", "main_trolley_speed", "aux_trolley_speed"),
    CELLS_TOPIC: ("main_hoist_kg", "aux_hoist_kg"),
    ANGLE_TOPIC: ("angle", "source"),
}

# rcl's rules for a name token: a letter or '_' first, then letters, digits, '_'
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def normalize_namespace(namespace: str) -> str:
    """``''`` or ``'/'`` -> ``'/'``; ``'crane2'``, ``'/crane2/'`` -> ``'/crane2'``.

    Raises ValueError for a namespace ROS would refuse (a node started with it would die).
    """
    tokens = namespace.strip().strip("/").split("/") if namespace.strip("/ ") else []
    for token in tokens:
        if not _TOKEN.fullmatch(token) or "__" in token:
            raise ValueError(f"namespace {namespace!r} is not a valid ROS namespace: each part must be "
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
