"""ros2 launch file: the same suite as bringup.py (evolver, N evaluators, policy server, recorder), rendered from the
one suite description (amfea_ros.orchestration.suite), for ``ros2 launch``.

    ros2 launch launch_scripts/amfea.launch.py evaluators:=4 tasks:=MT10 generations:=200
    ros2 launch amfea_ros amfea.launch.py namespace:=/run2      # once registered (python -m amfea_ros.tools.ament)
    ros2 launch launch_scripts/amfea.launch.py serve:=runs/latest arm:=reach-v3   # a finished run, and the arm

Every setting of the evolver (amfea_ros/settings.py) is a launch argument of the same name (left empty, it is not
given: the evolver's default, or on a resume the run's recorded value), as are ``evaluators``, ``fast_env`` (the
evaluators') and ``namespace`` (of every node). Without ``output_dir`` a run goes into a new folder under runs/.
Nodes are named ``evolver``, ``policy_server``, ``recorder`` (``bag:=false``: none) and ``evaluator_<i>``; the launch
shuts down when the evolver exits.
"""

import os
import sys
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, GroupAction, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node, PushRosNamespace

from amfea_ros.orchestration import auth
from amfea_ros.orchestration import suite as described
from amfea_ros.orchestration.processes import suite_evaluators
from amfea_ros.orchestration.rundir import new_run_folder
from amfea_ros.settings import NODE_SETTINGS, PACKAGE_YAML, SPECS, Settings, yaml_value


def typed(name: str, text: str):
    """A launch argument (text) as its setting's type."""
    kind = SPECS[name].type
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"launch argument {name} must be true or false, got {text!r}")
        return text.lower() == "true"
    return kind(text)


def launch_text(value) -> str:
    """A setting's value as a launch argument's text: YAML's, but a string unquoted (``typed`` reads it back)."""
    return value if isinstance(value, str) else yaml_value(value)


def rendered(spec: described.NodeSpec):
    """One node of the suite description (amfea_ros.orchestration.suite) as a launch_ros node."""
    parameters = [PACKAGE_YAML, spec.parameters] if spec.params_file else [spec.parameters]
    return Node(name=spec.name, exec_name=spec.name, arguments=["-m", f"amfea_ros.nodes.{spec.module}"],
                parameters=parameters, executable=sys.executable, output="screen")


def launched(specs: list[described.NodeSpec], namespace: str):
    """The suite's nodes in one group; the launch shuts down when the first of them (evolver, or the policy
    server of a served run) exits."""
    nodes = [rendered(spec) for spec in specs]
    return [GroupAction([*([PushRosNamespace(namespace)] if namespace else []), *nodes]),
            RegisterEventHandler(OnProcessExit(target_action=nodes[0], on_exit=[EmitEvent(event=Shutdown())]))]


def served_nodes(namespace: str, run: str, arm: str):
    """``serve:=RUN_DIR``: the policy server on a finished run (every file checked first) and, with ``arm:=TASK``,
    the arm on that task's topics."""
    from amfea_ros.orchestration.policyfile import load_policies

    served = load_policies(run)  # a bad file: an error naming it, before any node starts
    steps, seed = described.SERVE_STEPS, Settings().run.seed
    arm_spec = described.arm_parameters(served.tasks, arm, seed, steps) if arm else None
    return launched(described.served_suite(os.path.abspath(run), arm_spec), namespace)


def nodes(context):
    evaluators_text = LaunchConfiguration("evaluators").perform(context)
    namespace = LaunchConfiguration("namespace").perform(context)
    serve = LaunchConfiguration("serve").perform(context)
    if serve:
        return served_nodes(namespace, serve, LaunchConfiguration("arm").perform(context))
    fast_env = typed("fast_env", LaunchConfiguration("fast_env").perform(context))
    workers_text = LaunchConfiguration("workers").perform(context)
    n, workers = suite_evaluators(int(evaluators_text) if evaluators_text else None,
                                  typed("workers", workers_text) if workers_text else None)
    # Only the arguments given (an empty text is "not given"): a resumed run takes the others from its config.json.
    given = {name: LaunchConfiguration(name).perform(context) for name in NODE_SETTINGS["evolver"]}
    overrides = {name: typed(name, text) for name, text in given.items() if text != ""}
    # The run folder (a new one under runs/ by default) and its key, the membership every node of the run holds.
    out = Path(overrides.get("output_dir") or new_run_folder(Settings().updated(
        **{k: v for k, v in overrides.items() if k in ("tasks", "seed")})))
    out.mkdir(parents=True, exist_ok=True)
    key_file = str(auth.run_key_file(overrides.pop("key_file", ""), out))
    overrides["output_dir"] = str(out.resolve())
    bag = LaunchConfiguration("bag").perform(context).lower() == "true"
    nodes = described.run_suite(overrides, key_file, str(out.resolve()), evaluators=n, workers=workers,
                                fast_env=fast_env, tag=described.evaluator_tag(), bag=bag)
    return launched(nodes, namespace)


def generate_launch_description():
    arguments = [DeclareLaunchArgument("evaluators", default_value="",
                                       description="evaluator processes, each evaluating in its own process unless "
                                       "workers is given (empty: one evaluator on a worker process per core)"),
                 DeclareLaunchArgument("workers", default_value="", description=f"{SPECS['workers'].help} (empty: "
                                       "not given)"),
                 DeclareLaunchArgument("bag", default_value="true", description="record the run's topics into "
                                       "<run>/bag (a ROS 2 bag in MCAP); false: no bag"),
                 DeclareLaunchArgument("namespace", default_value="", description="namespace of every node, e.g. "
                                       "/run2 (topics /run2/amfea/...)"),
                 DeclareLaunchArgument("fast_env", default_value=launch_text(SPECS["fast_env"].default),
                                       description=SPECS["fast_env"].help),
                 DeclareLaunchArgument("serve", default_value="", description="serve a finished run (its folder, "
                                       "best/ or one .npz): the policy server without evolver or evaluators"),
                 DeclareLaunchArgument("arm", default_value="", description="with serve: a simulated arm on this "
                                       "task of the run (name, slug or index), 500-step episodes")]
    arguments += [DeclareLaunchArgument(name, default_value="", description=f"{SPECS[name].help} (default: "
                                        f"{launch_text(SPECS[name].default)!r}; empty: not given)")
                  for name in NODE_SETTINGS["evolver"]]
    return LaunchDescription([*arguments, OpaqueFunction(function=nodes)])
