"""ros2 launch file: the same suite as bringup.py (evolver, N evaluators, policy server), for ``ros2 launch``.

    ros2 launch launch_scripts/amfea.launch.py evaluators:=4 tasks:=MT10 generations:=200

Every setting of the evolver (amfea_ros/settings.py) is a launch argument of the same name and default; the
launch shuts down when the evolver exits.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from amfea_ros.settings import NODE_SETTINGS, PACKAGE_YAML, SPECS


def typed(name: str, text: str):
    """A launch argument (text) as its setting's type."""
    kind = SPECS[name].type
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"launch argument {name} must be true or false, got {text!r}")
        return text.lower() == "true"
    return kind(text)


def launch_text(value) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def nodes(context):
    n = int(LaunchConfiguration("evaluators").perform(context))
    overrides = {name: typed(name, LaunchConfiguration(name).perform(context)) for name in NODE_SETTINGS["evolver"]}
    python_node = dict(executable="python3", output="screen")
    evolver = Node(name="evolver", arguments=["-m", "amfea_ros.nodes.evolver"], parameters=[PACKAGE_YAML, overrides],
                   **python_node)
    actions = [
        evolver,
        Node(name="policy_server", arguments=["-m", "amfea_ros.nodes.policy_server"], parameters=[PACKAGE_YAML],
             **python_node),
        RegisterEventHandler(OnProcessExit(target_action=evolver, on_exit=[EmitEvent(event=Shutdown())])),
    ]
    actions += [
        Node(name="evaluator", arguments=["-m", "amfea_ros.nodes.evaluator"],
             parameters=[PACKAGE_YAML, {"evaluator_id": f"evaluator_{i}"}], **python_node)
        for i in range(n)
    ]
    return actions


def generate_launch_description():
    arguments = [DeclareLaunchArgument("evaluators", default_value=str(os.cpu_count() or 1),
                                       description="evaluator processes")]
    arguments += [DeclareLaunchArgument(name, default_value=launch_text(SPECS[name].default),
                                        description=SPECS[name].help) for name in NODE_SETTINGS["evolver"]]
    return LaunchDescription([*arguments, OpaqueFunction(function=nodes)])
