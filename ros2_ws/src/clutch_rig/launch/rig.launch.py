"""Launch the rig: the real-time sim node, the 2-3 shift controller and optionally the recorder.

    ros2 launch clutch_rig rig.launch.py [record:=true bag:=/tmp/rig.mcap]
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    record = LaunchConfiguration("record")
    bag = LaunchConfiguration("bag")
    return LaunchDescription(
        [
            DeclareLaunchArgument("record", default_value="false"),
            DeclareLaunchArgument("bag", default_value="rig.mcap"),
            Node(package="clutch_rig", executable="sim", name="clutch_rig_sim", output="screen"),
            Node(
                package="clutch_rig",
                executable="shift_controller",
                name="shift_controller",
                output="screen",
            ),
            Node(
                package="clutch_rig",
                executable="record",
                name="recorder",
                arguments=["-o", bag],
                output="screen",
                condition=IfCondition(record),
            ),
        ]
    )
