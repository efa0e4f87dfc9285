"""ros2 launch ladle_twin_ros twin.launch.py [mode:=angle|hoist] [use_sim_time:=true] [namespace:=/crane2]
                                           [plc_config:=FILE] [hmi_config:=FILE] [foxglove_port:=8765]
                                           [estimate_c:=true] [twin_nodes:=crane_model_node,friction_node]
                                           [frame_prefix:=crane2/] [runway_position:=40.0]
                                           [foxglove_cranes:=/crane1,/crane2] [pour_control:=true]

Starts the twin's four nodes with config/twin.yaml (or those of twin_nodes: the rest run on
other hosts), as `ladle-twin run` does on machines without ros2 launch, and, when their
argument is given, plc_bridge_node (PLC tag map), hmi_server_node (HMI OPC UA server config),
foxglove_node and estimator_node (c online). frame_prefix and runway_position place the crane
in a TF tree shared with other cranes (docs/deployment.md). Respawns a node that dies.
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from ladle_twin_ros.params import FOLLOWS, load_twin_params

NODES = ("crane_model_node", "friction_node", "flow_node", "comparator_node")
# optional node -> (its launch argument, the node parameter it sets)
OPTIONAL = {
    "plc_bridge_node": ("plc_config", "plc_config"),
    "hmi_server_node": ("hmi_config", "hmi_config"),
    "foxglove_node": ("foxglove_port", "port"),
}


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory("ladle_twin_ros"), "config", "twin.yaml")
    use_sim_time = LaunchConfiguration("use_sim_time")
    namespace = LaunchConfiguration("namespace")
    mode = LaunchConfiguration("mode")
    twin_nodes = LaunchConfiguration("twin_nodes")
    flow = load_twin_params(Path(params)).flow_node
    nodes = []
    for name in NODES:
        overrides = {"use_sim_time": use_sim_time}
        if name == "flow_node":
            overrides["mode"] = mode
        # what a node takes from the flow's parameters (it runs by the same rule on the same charge)
        for (follower, parameter), leader in FOLLOWS.items():
            if follower == name and leader == "flow_node":
                overrides[parameter] = mode if parameter == "mode" else getattr(flow, parameter)
        if name == "crane_model_node":
            # typed: an empty prefix must stay a string, not YAML's null
            overrides["frame_prefix"] = ParameterValue(LaunchConfiguration("frame_prefix"), value_type=str)
            overrides["runway_position"] = ParameterValue(LaunchConfiguration("runway_position"),
                                                          value_type=float)
        wanted = IfCondition(PythonExpression(["'", name, "' in '", twin_nodes, "'.split(',')"]))
        nodes.append(Node(package="ladle_twin_ros", executable=name, name=name, namespace=namespace,
                          parameters=[params, overrides], respawn=True, respawn_delay=1.0, output="screen",
                          condition=wanted))
    for name, (argument, parameter) in OPTIONAL.items():
        value = LaunchConfiguration(argument)
        given = {"use_sim_time": use_sim_time, parameter: value}
        if name == "foxglove_node":
            given["cranes"] = ParameterValue(LaunchConfiguration("foxglove_cranes"), value_type=str)
        nodes.append(Node(package="ladle_twin_ros", executable=name, name=name, namespace=namespace,
                          parameters=[params, given],
                          respawn=True, respawn_delay=1.0, output="screen",
                          condition=IfCondition(PythonExpression(["'", value, "' != ''"]))))
    for name, argument in (("estimator_node", "estimate_c"), ("pour_controller_node", "pour_control")):
        nodes.append(Node(package="ladle_twin_ros", executable=name, name=name, namespace=namespace,
                          parameters=[params, {"use_sim_time": use_sim_time}], respawn=True,
                          respawn_delay=1.0, output="screen",
                          condition=IfCondition(LaunchConfiguration(argument))))
    return LaunchDescription([
        DeclareLaunchArgument("use_sim_time", default_value="false"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("mode", default_value="angle", description="angle or hoist"),
        DeclareLaunchArgument("plc_config", default_value="",
                              description="PLC tag map: starts plc_bridge_node"),
        DeclareLaunchArgument("hmi_config", default_value="",
                              description="HMI server config: starts hmi_server_node"),
        DeclareLaunchArgument("foxglove_port", default_value="",
                              description="starts foxglove_node on this port"),
        DeclareLaunchArgument("estimate_c", default_value="false",
                              description="true: starts estimator_node (c online, twin/flow_estimate)"),
        DeclareLaunchArgument("pour_control", default_value="false",
                              description="true: starts pour_controller_node (pour_target -> hoist_cmd)"),
        DeclareLaunchArgument("twin_nodes", default_value=",".join(NODES),
                              description="the twin's nodes to start here (the others on other hosts)"),
        DeclareLaunchArgument("frame_prefix", default_value="",
                              description="before the crane's TF frames, e.g. crane2/ (cranes in one tree)"),
        DeclareLaunchArgument("runway_position", default_value="0.0",
                              description="m along the runway (world y) where this crane's bridge stands"),
        DeclareLaunchArgument("foxglove_cranes", default_value="",
                              description="namespaces foxglove_node serves: /crane1,/crane2 (default: own)"),
        *nodes,
    ])
