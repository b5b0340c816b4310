"""The node suite described once, without ROS: which nodes a run or a served run has, their names and the
parameters each gets. ``launch_scripts/bringup.py`` renders it as command lines, ``launch_scripts/amfea.launch.py``
as ``launch_ros`` nodes.

A run: the evolver (first: it claims the namespace and the run folder before anyone joins; only the settings given,
so that a resumed run takes the others from its config.json), N evaluators, the policy server, the recorder and,
where asked, the simulated arm on one task's topics. A served run: the policy server on a finished run's policy
files and, where asked, the arm.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass, field

from ..transport.names import POLICY, find_task, task_slug

SERVE_STEPS = 500
"""Steps per arm episode when a finished run is served: Metaworld's evaluation length."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the suite: its node name, the module of ``amfea_ros.nodes`` it runs, and its parameters over the
    package's parameter file (``params_file`` false: only ``parameters``, as the evolver gets them)."""

    name: str
    module: str
    parameters: dict = field(default_factory=dict)
    params_file: bool = True


def evaluator_tag() -> str:
    """What makes this launch's evaluator ids unique across hosts and launches sharing a domain."""
    return f"{socket.gethostname()}-{os.getpid()}"


def arm_parameters(task_list: list[str], text: str, seed: int, steps: int) -> dict:
    """The arm's parameters for the task ``text`` names in ``task_list`` (ValueError naming the choices): its scene,
    and the topics of that task's index (a twin's own), so it never waits on a topic nobody serves."""
    k = find_task(task_list, text)
    token = task_slug(task_list[k], k, task_list.count(task_list[k]) > 1)
    return {"task": task_list[k], "seed": seed, "steps": steps, "observation_topic": f"{POLICY}/{token}/observation",
            "action_topic": f"{POLICY}/{token}/action"}


def run_suite(evolver: dict, key_file: str, out: str, *, evaluators: int, workers: int, fast_env: bool,
              tag: str, policy_server: bool = True, bag: bool = True, arm: dict | None = None) -> list[NodeSpec]:
    """The nodes of a run, the evolver first. ``evolver``: the settings given to it; ``key_file``: the run's key,
    every node's membership; ``out``: the run folder; ``workers``: each evaluator's worker processes (0: in the
    process); ``arm``: :func:`arm_parameters`, or None for no arm."""
    nodes = [NodeSpec("evolver", "evolver", {**evolver, "key_file": key_file}, params_file=False)]
    nodes += [NodeSpec(f"evaluator_{i}", "evaluator", {"evaluator_id": f"{tag}-{i}", "key_file": key_file,
                                                       "fast_env": fast_env, "workers": workers})
              for i in range(evaluators)]
    if policy_server:
        nodes.append(NodeSpec("policy_server", "policy_server", {"key_file": key_file}))
    if bag:
        nodes.append(NodeSpec("recorder", "recorder", {"output_dir": out}))
    if arm is not None:
        nodes.append(NodeSpec("arm_sim", "arm_sim", arm))
    return nodes


def served_suite(policies: str, arm: dict | None = None) -> list[NodeSpec]:
    """The nodes that serve a finished run: the policy server on ``policies`` (a run folder, its best/ or one
    file), first, and the arm (:func:`arm_parameters`) where given."""
    nodes = [NodeSpec("policy_server", "policy_server", {"policies": policies})]
    if arm is not None:
        nodes.append(NodeSpec("arm_sim", "arm_sim", arm))
    return nodes
