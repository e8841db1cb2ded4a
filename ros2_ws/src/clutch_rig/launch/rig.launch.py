"""Launch the rig: the real-time sim node, the 2-3 shift controller and optionally the recorder.

    ros2 launch clutch_rig rig.launch.py [namespace:=/clutch_rig] [sim_params:=FILE]
        [controller_params:=FILE] [record:=true bag:=/tmp/rig.mcap]

Every node is named after its executable (``sim``, ``shift_controller``, ``record``) and put in
``namespace`` by the standard ``__ns`` remapping (the nodes' own default is ``/clutch_rig`` too).
``sim_params`` and ``controller_params`` are parameter files (the shipped ones in
``share/clutch_rig/params/`` address the nodes as ``/**/sim`` and ``/**/shift_controller``, so
they work in any namespace); empty: the nodes' defaults.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.launch_context import LaunchContext
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context: LaunchContext) -> list[Node]:
    ns = LaunchConfiguration("namespace").perform(context)
    remap = ["--ros-args", "-r", f"__ns:={ns}"]

    def params(name: str) -> list[str]:
        path = LaunchConfiguration(name).perform(context)
        return ["--params-file", path] if path else []

    return [
        Node(package="clutch_rig", executable="sim", output="screen",
             arguments=[*remap, *params("sim_params")]),
        Node(package="clutch_rig", executable="shift_controller", output="screen",
             arguments=[*remap, *params("controller_params")]),
        Node(package="clutch_rig", executable="record", output="screen",
             arguments=["-o", LaunchConfiguration("bag").perform(context), *remap],
             condition=IfCondition(LaunchConfiguration("record"))),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="/clutch_rig",
                                  description="namespace of every rig node"),
            DeclareLaunchArgument("sim_params", default_value="",
                                  description="parameter file of the sim (empty: defaults)"),
            DeclareLaunchArgument("controller_params", default_value="",
                                  description="parameter file of the shift controller"),
            DeclareLaunchArgument("record", default_value="false"),
            DeclareLaunchArgument("bag", default_value="rig.mcap"),
            OpaqueFunction(function=_nodes),
        ]
    )
