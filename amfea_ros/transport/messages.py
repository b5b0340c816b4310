"""The suite's messages: importing the ``amfea_msgs`` interfaces, and packing engine state into messages.

Packing lives here so the nodes stay adapters: a node hands a lease or a record over and publishes what comes back.
"""

from __future__ import annotations

import importlib
import itertools

import numpy as np
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from ..policy.mlp import param_count
from ..runlog import env_steps_per_s
from .convert import flat_field, from_field, to_field

PACKAGE = "amfea_msgs"
BUILD_HINT = "python -m amfea_ros.tools.build_interfaces"


def available() -> bool:
    """Whether the interface package is built, with every interface this version uses (its action included) in
    their current form (a lease of task groups)."""
    try:
        msg = importlib.import_module(f"{PACKAGE}.msg")
        importlib.import_module(f"{PACKAGE}.action")
        return hasattr(msg, "EpisodeResult") and "group_sizes" in msg.GenotypeBatch.get_fields_and_field_types()
    except ImportError:
        return False


def import_actions():
    """``amfea_msgs.action`` (RunEpisode), or a clear error saying how to build it."""
    try:
        return importlib.import_module(f"{PACKAGE}.action")
    except ImportError as exc:
        raise ImportError(f"the ROS interface package {PACKAGE} is not built in this environment, or built by an "
                          f"earlier version without its action ({exc}). Build it with: {BUILD_HINT}") from exc


OBSERVATION_LAYOUT = (
    ("hand_xyz", 3), ("gripper_opening", 1), ("object1_xyz", 3), ("object1_quat_wxyz", 4), ("object2_xyz", 3),
    ("object2_quat_wxyz", 4), ("previous_frame", 18), ("goal_xyz", 3))
"""Metaworld's 39 observation values, in order (docs/ros_api.md, "Vectors"): the end effector's position (world,
metres), the gripper's opening (0 closed .. 1 open), the first and second object's position and orientation (zeros
where a task has no second object), the same 18 values of the previous frame, and the goal position (zeros where the
task hides it)."""
ACTION_LAYOUT = (("delta_xyz", 3), ("gripper_effort", 1))
"""The 4 action values, each in [-1, 1]: the end effector's displacement this step (x 1/100 m per unit: 1.0 moves it
1 cm, Metaworld's action_scale), and the gripper's effort (+1 closes, -1 opens)."""


def layout_label(layout) -> str:
    """``hand_xyz[0:3] gripper_opening[3:4] ...``: each segment of a vector by name and index range."""
    parts, start = [], 0
    for name, size in layout:
        parts.append(f"{name}[{start}:{start + size}]")
        start += size
    return " ".join(parts)


def labelled(values, layout) -> Float32MultiArray:
    """A Float32MultiArray of one dimension whose label names each segment of ``values`` (:func:`layout_label`),
    so that ``ros2 topic echo`` shows what each index is."""
    msg = Float32MultiArray(data=to_field(values, np.float32))
    size = sum(n for _, n in layout)
    msg.layout.dim = [MultiArrayDimension(label=layout_label(layout), size=size, stride=size)]
    return msg


def import_messages():
    """``amfea_msgs.msg`` and ``amfea_msgs.srv``, or a clear error saying how to build them."""
    try:
        return importlib.import_module(f"{PACKAGE}.msg"), importlib.import_module(f"{PACKAGE}.srv")
    except ImportError as exc:
        raise ImportError(f"the ROS interface package {PACKAGE} is not built in this environment ({exc}). "
                          f"Build it once with: {BUILD_HINT}") from exc


def genotype_batch(msg_types, lease, engine, settings, run_id: str, episode_seeds: list[int]):
    """A GenotypeBatch carrying ``lease``'s individuals (grouped by task, as the lease holds them), each decoded for
    its task straight into the message's one flat array, with the run's evaluation."""
    from ..envs.rollout import EvalSettings  # (MuJoCo with it: only the evolver packs leases)

    msg = msg_types.GenotypeBatch()
    msg.run_id, msg.generation, msg.lease_id, msg.evaluator_id = run_id, lease.generation, lease.lease_id, \
        lease.evaluator_id
    tasks = [engine.skill_factor(i) for i in lease.individual_ids]
    groups = [(task, sum(1 for _ in run)) for task, run in itertools.groupby(tasks)]
    architectures = [engine.space.architectures[task] for task, _ in groups]
    set_groups(msg, [task for task, _ in groups], [engine.task_names[task] for task, _ in groups],
               [size for _, size in groups], architectures)
    msg.individual_ids = to_field(lease.individual_ids, np.uint64)
    counts = [param_count(architectures[g]) for g, (_, size) in enumerate(groups) for _ in range(size)]
    msg.parameters = flat_field(sum(counts), np.float32)
    params, at = from_field(msg.parameters, np.float32), 0
    for individual, count in zip(lease.individual_ids, counts):
        params[at:at + count] = engine.decode(individual)
        at += count
    EvalSettings.of(settings).to_message(msg)  # episodes, steps, goals, seed, activation, the bonus
    msg.episode_seeds = to_field(episode_seeds, np.uint64)
    return msg


def set_groups(msg, task_indices, tasks, sizes, architectures) -> None:
    """A lease's task groups (GenotypeBatch): per group its task's index and name, its individuals, its widths."""
    msg.task_indices = to_field(task_indices, np.uint32)
    msg.tasks = list(tasks)
    msg.group_sizes = to_field(sizes, np.uint32)
    msg.layers = to_field([len(a) for a in architectures], np.uint32)
    msg.architectures = to_field([w for a in architectures for w in a], np.uint32)


def held_out_batch(msg_types, lease, run_id: str):
    """A GenotypeBatch asking for the held-out evaluation of ``lease.held_out`` (one policy of one task, a validation
    candidate or a deployed policy): one group of one, the job's key as its individual id."""
    job = lease.held_out
    msg = msg_types.GenotypeBatch()
    msg.run_id, msg.generation, msg.lease_id, msg.evaluator_id = run_id, lease.generation, lease.lease_id, \
        lease.evaluator_id
    set_groups(msg, [job.index], [job.task], [1], [job.architecture])
    msg.activation = job.activation
    msg.individual_ids = to_field([job.key], np.uint64)
    msg.parameters = to_field(job.params, np.float32)
    msg.episodes, msg.seed, msg.held_out_protocol = job.episodes, job.seed, job.protocol
    msg.steps, msg.goals = 1, "fixed"  # unused: Metaworld's protocol sets its own episode length and goals
    return msg


def rmp_array(rmp: np.ndarray):
    """The RMP tensor as a std_msgs/Float32MultiArray with labelled dims (task, mate_task, layer)."""
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension

    rmp = rmp.astype(np.float32)
    k, _, layers = rmp.shape
    msg = Float32MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="task", size=k, stride=k * k * layers),
        MultiArrayDimension(label="mate_task", size=k, stride=k * layers),
        MultiArrayDimension(label="layer", size=layers, stride=layers),
    ]
    msg.data = to_field(rmp.ravel(), np.float32)
    return msg


def generation_stats(msg_types, record: dict, stamp, run_id: str):
    """A GenerationStats of a run-log record, stamped ``stamp`` (builtin_interfaces/Time)."""
    msg = msg_types.GenerationStats()
    msg.header.stamp, msg.header.frame_id = stamp, ""
    msg.run_id, msg.generation, msg.tasks = run_id, int(record["generation"]), list(record["tasks"])
    msg.best_fitness = to_field(record["best_fitness"], np.float64)
    msg.median_fitness = to_field(record["median_fitness"], np.float64)
    msg.best_success = to_field(record["best_success"], np.float32)
    msg.training_success = float(np.mean(record["best_success"]))
    msg.held_out_success = float(record.get("held_out_success", np.nan))
    msg.held_out_success_per_task = to_field(record.get("held_out_success_per_task", []), np.float32)
    msg.held_out_episodes = int(record.get("held_out_episodes", 0))
    msg.evaluations, msg.env_steps = int(record["evaluations"]), int(record["env_steps"])
    msg.env_steps_total = int(record["env_steps_total"])
    msg.env_steps_per_s = env_steps_per_s(record)
    msg.train_time, msg.eval_time = float(record["train_time"]), float(record["eval_time"])
    msg.evaluators, msg.reassigned = int(record.get("evaluators", 0)), int(record.get("reassigned", 0))
    rejected = record.get("rejected", 0)
    msg.rejected = int(sum(rejected.values()) if isinstance(rejected, dict) else rejected)
    return msg


def best_policy(msg_types, run_id: str, engine, task: int, activation: str, best: dict):
    """A BestPolicy of ``best`` (from ``engine.best(task)``)."""
    out = msg_types.BestPolicy()
    out.run_id, out.task_index, out.task = run_id, task, engine.task_names[task]
    out.architecture = to_field(engine.space.architectures[task], np.uint32)
    out.activation = activation
    out.parameters = to_field(best["params"], np.float32)
    out.fitness, out.success = best["fitness"], best["success"]
    out.generation, out.individual_id = engine.generation, best["individual_id"]
    return out


def best_policy_of_file(msg_types, policy, run_id: str = ""):
    """A BestPolicy of a best-policy file (amfea_ros.orchestration.policyfile.PolicyFile), as the run published it."""
    out = msg_types.BestPolicy()
    out.run_id, out.task_index, out.task = run_id or policy.run_id, policy.index, policy.task
    out.architecture = to_field(policy.architecture, np.uint32)
    out.activation = policy.activation
    out.parameters = to_field(policy.params, np.float32)
    out.fitness = policy.fitness if np.isfinite(policy.fitness) else 0.0
    out.success = policy.success if np.isfinite(policy.success) else 0.0
    out.generation = max(policy.generation, 0)
    return out
