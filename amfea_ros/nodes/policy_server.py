"""The policy server: keeps the current best policy of every task and turns observations into actions.

Per task: ``/amfea/policy/<task>/observation`` in (std_msgs/Float32MultiArray, 39 values) and
``/amfea/policy/<task>/action`` out (std_msgs/Float32MultiArray, 4 values), where <task> is the task name with
``-`` as ``_`` (e.g. ``reach_v3``; twin tasks get a ``_<index>`` suffix). Service ``/amfea/get_action``
(amfea_msgs/srv/GetAction) for one-shot queries.
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, String

from ..core.tasks import ACT_DIM, COMPLEXITY, OBS_DIM
from ..policy.mlp import MLPPolicy
from ..transport import names, qos
from ..transport.convert import from_field, to_field
from ..transport.messages import import_messages
from ..transport.names import task_slug
from .common import Health, declare_settings, run_node

msg_types, srv_types = import_messages()

MAX_TASKS = 1000
MAX_WIDTH = 4096
"""Bounds on what a best-policy message may ask the server to build (a forged one cannot exhaust memory)."""


class PolicyServerNode(Node):
    def work_in_hand(self) -> bool:
        """Nothing a stop could lose: a signal ends this node cleanly (exit 0)."""
        return False

    def __init__(self) -> None:
        super().__init__("policy_server")
        self.prefix = declare_settings(self, "policy_server").policy_server.topic_prefix.rstrip("/")
        self.policies: dict[int, tuple[MLPPolicy, object]] = {}
        self.tasks: list[str] = []
        self.streams: dict[int, tuple] = {}
        self.create_subscription(msg_types.BestPolicy, names.BEST_POLICY, self.on_best, qos.LATCHED_MANY)
        self.create_subscription(String, names.TASKS, self.on_tasks, qos.LATCHED)
        self.create_service(srv_types.GetAction, names.GET_ACTION, self.on_get_action)
        self.health = Health(self, "policy_server")

    def on_tasks(self, msg) -> None:
        tasks = [t for t in msg.data.split(",") if t]
        unknown = [t for t in tasks if t not in COMPLEXITY]
        if not tasks or unknown or len(tasks) > MAX_TASKS:
            return self.health.reject("bad_tasks", f"task list {msg.data[:200]!r}: unknown {unknown[:5]} or empty")
        if tasks == self.tasks:
            return
        if self.tasks and tasks[: len(self.tasks)] != self.tasks:
            # a new run with other tasks: policies of the old task indices no longer apply
            self.get_logger().info("the task list changed: dropping the policies of the previous run")
            self.policies.clear()
        self.tasks = tasks
        for k, task in enumerate(tasks):
            if k in self.streams:
                continue
            slug = task_slug(task, k, tasks.count(task) > 1)
            pub = self.create_publisher(Float32MultiArray, f"{self.prefix}/{slug}/action", qos.STREAM)
            sub = self.create_subscription(
                Float32MultiArray, f"{self.prefix}/{slug}/observation",
                lambda m, k=k: self.on_observation(k, m), qos.STREAM,
            )
            self.streams[k] = (pub, sub)
        self.get_logger().info(f"serving {len(tasks)} tasks under {self.prefix}/<task>/{{observation,action}}")

    def on_best(self, msg) -> None:
        arch = tuple(int(a) for a in from_field(msg.architecture, np.uint32))
        where = f"best policy for task {msg.task_index} ({msg.task[:80]!r})"
        if self.tasks and (msg.task_index >= len(self.tasks) or self.tasks[msg.task_index] != msg.task):
            return self.health.reject("unknown_task", f"{where}: not in the task list {self.tasks}")
        if len(arch) < 2 or arch[0] != OBS_DIM or arch[-1] != ACT_DIM or max(arch) > MAX_WIDTH:
            return self.health.reject("bad_architecture", f"{where}: architecture {list(arch)[:10]}")
        params = from_field(msg.parameters, np.float32)
        if not np.all(np.isfinite(params)):
            return self.health.reject("non_finite", f"{where}: NaN/Inf parameters")
        try:
            policy = MLPPolicy(arch, params, msg.activation)
        except ValueError as exc:
            return self.health.reject("bad_parameters", f"{where}: {exc}")
        old = self.policies.get(msg.task_index)
        if old is not None and old[1].generation > msg.generation:
            return  # an older sample arriving late
        self.policies[msg.task_index] = (policy, msg)
        self.get_logger().info(f"task {msg.task_index} ({msg.task}): policy of generation {msg.generation}, "
                               f"fitness {msg.fitness:.1f}, success {msg.success:.2f}")

    def act(self, task_index: int, obs: np.ndarray) -> np.ndarray:
        policy, _ = self.policies[task_index]
        return policy(obs)

    def on_observation(self, task_index: int, msg) -> None:
        obs = from_field(msg.data, np.float32)
        if task_index not in self.policies:
            return self.health.reject("no_policy", f"observation for task {task_index} before any policy arrived")
        if obs.shape != (OBS_DIM,) or not np.all(np.isfinite(obs)):
            return self.health.reject("bad_observation", f"task {task_index}: observation must be {OBS_DIM} "
                                                         f"finite values, got {obs.size}")
        self.health.count("actions")
        out = Float32MultiArray()
        out.data = to_field(self.act(task_index, obs), np.float32)
        self.streams[task_index][0].publish(out)

    def resolve(self, task: str) -> int | None:
        if task.isdigit():
            return int(task)
        full = task if task.endswith("-v3") else f"{task}-v3"
        return self.tasks.index(full) if full in self.tasks else None

    def on_get_action(self, request, response):
        k = self.resolve(request.task)
        obs = from_field(request.observation, np.float32)
        if k is None or k not in self.policies:
            response.ok, response.message = False, f"no policy for task {request.task[:80]!r} (known: {self.tasks})"
            self.health.reject("no_policy", response.message)
        elif obs.shape != (OBS_DIM,) or not np.all(np.isfinite(obs)):
            response.ok, response.message = False, f"observation must be {OBS_DIM} finite values, got {obs.size}"
            self.health.reject("bad_observation", response.message)
        else:
            self.health.count("service_calls")
            action = self.act(k, obs)
            assert action.shape == (ACT_DIM,)
            response.ok, response.message = True, ""
            response.action = to_field(action, np.float32)
            response.generation = self.policies[k][1].generation
        return response


def main(argv: list[str] | None = None) -> int:
    return run_node(PolicyServerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
