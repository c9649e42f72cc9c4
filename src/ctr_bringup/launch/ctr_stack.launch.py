"""ROS 2 launch file of the CTR stack (for ROS 2 installs with launch_ros):

    ros2 launch ctr_bringup ctr_stack.launch.py [params_file:=FILE] [record:=true]

Starts the sim, trajectory and policy nodes with the shared parameter file (the same one
``ctr_launch`` uses on this project's PyPI ROS), and optionally ``ros2 bag record`` of /ctr/*.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = str(Path(get_package_share_directory("ctr_bringup"))
                         / "config" / "ctr_stack.yaml")
    params_file = LaunchConfiguration("params_file")
    nodes = [
        Node(package=package, executable=package, name=package, output="screen",
             parameters=[params_file])
        for package in ("ctr_sim_node", "ctr_trajectory_node", "ctr_policy_node")
    ]
    record = ExecuteProcess(
        cmd=["ros2", "bag", "record", "-s", "mcap", "--regex", "/ctr/.*"],
        output="screen", condition=IfCondition(LaunchConfiguration("record")))
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="parameter YAML for all nodes"),
        DeclareLaunchArgument("record", default_value="false",
                              description="record /ctr/* with ros2 bag"),
        *nodes,
        record,
    ])
