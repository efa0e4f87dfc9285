"""ros2 launch ladle_twin_ros twin.launch.py [mode:=angle|hoist] [use_sim_time:=true] [namespace:=/crane2]
                                           [plc_config:=FILE] [hmi_config:=FILE] [foxglove_port:=8765]
                                           [estimate_c:=true]

Starts the twin's four nodes with config/twin.yaml, as `ladle-twin run` does on
machines without ros2 launch, and, when their argument is given, plc_bridge_node
(PLC tag map), hmi_server_node (HMI OPC UA server config), foxglove_node and
estimator_node (c online). Respawns a node that dies.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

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
    nodes = []
    for name in NODES:
        overrides = {"use_sim_time": use_sim_time}
        if name == "flow_node":
            overrides["mode"] = mode
        nodes.append(Node(package="ladle_twin_ros", executable=name, name=name, namespace=namespace,
                          parameters=[params, overrides], respawn=True, respawn_delay=1.0, output="screen"))
    for name, (argument, parameter) in OPTIONAL.items():
        value = LaunchConfiguration(argument)
        nodes.append(Node(package="ladle_twin_ros", executable=name, name=name, namespace=namespace,
                          parameters=[params, {"use_sim_time": use_sim_time, parameter: value}],
                          respawn=True, respawn_delay=1.0, output="screen",
                          condition=IfCondition(PythonExpression(["'", value, "' != ''"]))))
    nodes.append(Node(package="ladle_twin_ros", executable="estimator_node", name="estimator_node",
                      namespace=namespace, parameters=[params, {"use_sim_time": use_sim_time}], respawn=True,
                      respawn_delay=1.0, output="screen",
                      condition=IfCondition(LaunchConfiguration("estimate_c"))))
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
        *nodes,
    ])
