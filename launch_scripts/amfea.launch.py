"""ros2 launch file for native ROS 2 Jazzy installs (the PyPI wheels have no launch): the same suite as bringup.py.

    ros2 launch launch_scripts/amfea.launch.py evaluators:=4 tasks:=MT10 generations:=200
"""

import os
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PARAMS = str(Path(__file__).resolve().parents[1] / "amfea_ros" / "config" / "amfea.yaml")


def nodes(context):
    n = int(LaunchConfiguration("evaluators").perform(context))
    evolver_overrides = {
        key: LaunchConfiguration(key).perform(context) for key in ("tasks", "output_dir")
    }
    evolver_overrides["generations"] = int(LaunchConfiguration("generations").perform(context))
    evolver_overrides["pop_per_task"] = int(LaunchConfiguration("pop_per_task").perform(context))
    python_node = dict(executable="python3", output="screen")
    actions = [
        Node(name="evolver", arguments=["-m", "amfea_ros.nodes.evolver"], parameters=[PARAMS, evolver_overrides],
             **python_node),
        Node(name="policy_server", arguments=["-m", "amfea_ros.nodes.policy_server"], parameters=[PARAMS],
             **python_node),
    ]
    actions += [
        Node(name="evaluator", arguments=["-m", "amfea_ros.nodes.evaluator"],
             parameters=[PARAMS, {"evaluator_id": f"evaluator_{i}"}], **python_node)
        for i in range(n)
    ]
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("evaluators", default_value=str(os.cpu_count() or 1)),
        DeclareLaunchArgument("tasks", default_value="MT10"),
        DeclareLaunchArgument("generations", default_value="100"),
        DeclareLaunchArgument("pop_per_task", default_value="60"),
        DeclareLaunchArgument("output_dir", default_value="runs/ros"),
        OpaqueFunction(function=nodes),
    ])
