"""ros2 launch ladle_twin_ros twin.launch.py [mode:=angle|hoist] [use_sim_time:=true] [namespace:=/crane2]

Starts the twin's four nodes with config/twin.yaml, as `ladle-twin run` does on
machines without ros2 launch. Respawns a node that dies.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ("crane_model_node", "friction_node", "flow_node", "comparator_node")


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
    return LaunchDescription([
        DeclareLaunchArgument("use_sim_time", default_value="false"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("mode", default_value="angle", description="angle or hoist"),
        *nodes,
    ])
