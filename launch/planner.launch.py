"""The planner_scp node alone (for Astrobee's own choreographer, or choreographer_sim started elsewhere).

    ros2 launch planner_scp planner.launch.py
    ros2 launch planner_scp planner.launch.py params_file:=/path/to/my_planner.yaml namespace:=bumble

The node loads the shipped config/planner_scp.yaml; params_file (optional) overrides it. DDS: the
user's ROS environment (ROS_DOMAIN_ID, RMW, discovery settings; loopback only where none is set).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

PACKAGE = "planner_scp"


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    defaults = os.path.join(share, "config", "planner_scp.yaml")
    user = LaunchConfiguration("params_file")
    has_user = PythonExpression(["'", user, "' != ''"])
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value="", description="parameters overriding planner_scp.yaml"),
        DeclareLaunchArgument("namespace", default_value="", description="robot namespace"),
        Node(package=PACKAGE, executable="planner_scp", name="planner_scp", namespace=LaunchConfiguration("namespace"),
             parameters=[defaults, user], output="screen", condition=IfCondition(has_user)),
        Node(package=PACKAGE, executable="planner_scp", name="planner_scp", namespace=LaunchConfiguration("namespace"),
             parameters=[defaults], output="screen", condition=UnlessCondition(has_user)),
    ])
