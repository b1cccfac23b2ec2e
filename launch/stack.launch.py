"""The whole stand-in stack as separate nodes: planner_scp, choreographer, simulator, trapezoidal planner, recorder.

    ros2 launch planner_scp stack.launch.py
    ros2 launch planner_scp stack.launch.py real_time_factor:=10 record:=false bag_dir:=/tmp/bags

Any node can be left out and replaced by a real one (e.g. Astrobee's simulator serving gnc/control):
start the others with ros2 run. Parameters: config/planner_scp.yaml (planner) and
config/choreographer_sim.yaml (choreographer, simulator, planner_trapezoidal). The choreographer
flies through the simulator's gnc/control/{goal,cancel,feedback,result} topics. DDS: the user's ROS
environment (ROS_DOMAIN_ID, RMW, discovery settings; loopback only where none is set).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "planner_scp"


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    planner_params = os.path.join(share, "config", "planner_scp.yaml")
    sim_params = os.path.join(share, "config", "choreographer_sim.yaml")
    ns = LaunchConfiguration("namespace")
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="", description="robot namespace"),
        DeclareLaunchArgument("real_time_factor", default_value="1.0", description="sim seconds per wall second"),
        DeclareLaunchArgument("record", default_value="true", description="record every topic into a bag"),
        DeclareLaunchArgument("bag_dir", default_value="bags", description="where the recorder writes"),
        Node(package=PACKAGE, executable="recorder", name="recorder", namespace=ns,
             arguments=["--bag-dir", LaunchConfiguration("bag_dir")], output="screen",
             condition=IfCondition(LaunchConfiguration("record"))),
        Node(package=PACKAGE, executable="planner_scp", name="planner_scp", namespace=ns,
             parameters=[planner_params], output="screen"),
        Node(package=PACKAGE, executable="planner_trapezoidal", name="planner_trapezoidal", namespace=ns,
             parameters=[sim_params], output="screen"),
        Node(package=PACKAGE, executable="simulator", name="simulator", namespace=ns,
             parameters=[sim_params, {"real_time_factor": LaunchConfiguration("real_time_factor")}],
             output="screen"),
        Node(package=PACKAGE, executable="choreographer", name="choreographer", namespace=ns,
             parameters=[sim_params], output="screen"),
    ])
