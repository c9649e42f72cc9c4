"""ROS 2 launch file of the CTR stack (for ROS 2 installs with launch_ros):

    ros2 launch ctr_bringup ctr_stack.launch.py [controller:=policy|jacobian]
        [policy:=NAME_OR_DIR] [record:=true] [rviz:=true] [params_file:=FILE]
        [use_sim_time:=true] [lockstep:=true]

Starts the sim, trajectory and policy nodes with the shared parameter file, and optionally
the recorder (``ctr_record``, /ctr/* to an MCAP bag) and rviz2 with the shipped config. The
arguments, their defaults and the nodes they reach are those of ``ctr_launch`` (one table,
``ctr_bringup.launcher``), so both start the same stack.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from ctr_bringup.launcher import (ARGUMENT_PARAMETERS, BOOLEAN, IMPLIED_BY, LAUNCH_ARGUMENTS,
                                  NODES, PACKAGE, PARAMS_FILE, RECORDER, RVIZ, RVIZ_FILE)


def _parameter(name: str) -> ParameterValue:
    """The node parameter an argument sets: a boolean one also true when the argument that
    implies it is (use_sim_time with lockstep)."""
    if name in IMPLIED_BY:
        either = PythonExpression(["'", LaunchConfiguration(name), "' == 'true' or '",
                                   LaunchConfiguration(IMPLIED_BY[name]), "' == 'true'"])
        return ParameterValue(either, value_type=bool)
    value_type = bool if name in {a.name for a in LAUNCH_ARGUMENTS if a.choices == BOOLEAN} \
        else str
    return ParameterValue(LaunchConfiguration(name), value_type=value_type)


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory(PACKAGE)
    defaults = {"params_file": os.path.join(share, "config", PARAMS_FILE)}
    declared = [
        DeclareLaunchArgument(argument.name,
                              default_value=defaults.get(argument.name, argument.default),
                              description=argument.description,
                              choices=list(argument.choices) or None)
        for argument in LAUNCH_ARGUMENTS
    ]
    nodes = [
        Node(package=spec.package, executable=spec.executable, name=spec.package,
             output="screen",
             parameters=[LaunchConfiguration("params_file"),
                         {name: _parameter(name) for name, labels in ARGUMENT_PARAMETERS.items()
                          if spec.label in labels}])
        for spec in NODES
    ]
    recorder = Node(package=RECORDER.package, executable=RECORDER.executable, output="screen",
                    condition=IfCondition(LaunchConfiguration("record")))
    rviz = Node(package=RVIZ.package, executable=RVIZ.executable, output="screen",
                arguments=["-d", os.path.join(share, "rviz", RVIZ_FILE)],
                parameters=[{"use_sim_time": _parameter("use_sim_time")}],
                condition=IfCondition(LaunchConfiguration("rviz")))
    return LaunchDescription([*declared, recorder, *nodes, rviz])
