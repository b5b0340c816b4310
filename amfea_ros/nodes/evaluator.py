"""An evaluator node: takes the genotype batches addressed to it, runs them on Metaworld, returns fitness.

    python -m amfea_ros.nodes.evaluator --ros-args -p evaluator_id:=ws2-1

Any number can run, each its own process, on any host of the DDS domain; they announce themselves by heartbeat and
the evolver starts leasing them work. Envs are built on first use per task and kept.
"""

from __future__ import annotations

import os
import socket
import time
from collections import deque

import numpy as np
from rclpy.node import Node

from ..core.tasks import COMPLEXITY
from ..envs import EvalSettings, TaskEvaluator
from ..policy.mlp import param_count
from ..transport import qos
from ..transport.convert import float_or_none, from_field, to_field
from ..transport.interfaces import import_messages
from .common import run_node

msg_types, _ = import_messages()

PARAMETERS = {"evaluator_id": "", "heartbeat_period_s": 0.5, "fast_env": True}


class EvaluatorNode(Node):
    def __init__(self) -> None:
        super().__init__("evaluator")
        p = {name: self.declare_parameter(name, default).value for name, default in PARAMETERS.items()}
        self.fast_env = bool(p["fast_env"])
        self.evaluator_id = p["evaluator_id"] or f"{socket.gethostname()}-{os.getpid()}"
        self.pub_fitness = self.create_publisher(msg_types.FitnessBatch, "/amfea/fitness", qos.WORK)
        self.pub_status = self.create_publisher(msg_types.EvaluatorStatus, "/amfea/evaluator_status", qos.STATUS)
        self.create_subscription(msg_types.GenotypeBatch, "/amfea/genotypes", self.on_batch, qos.WORK)
        self.create_timer(p["heartbeat_period_s"], self.heartbeat)
        self.queue: deque = deque()
        self.current = None  # (msg, evaluator, params, results, started)
        self.evaluators: dict[tuple, TaskEvaluator] = {}
        self.evaluations = 0
        self.env_steps = 0
        self.heartbeat()
        self.get_logger().info(f"evaluator {self.evaluator_id} ready")

    @property
    def busy(self) -> bool:
        return self.current is not None or bool(self.queue)

    def heartbeat(self) -> None:
        msg = msg_types.EvaluatorStatus()
        msg.evaluator_id, msg.hostname, msg.pid = self.evaluator_id, socket.gethostname(), os.getpid()
        msg.state = "busy" if self.current is not None else "idle"
        msg.lease_id = self.current[0].lease_id if self.current is not None else 0
        msg.evaluations, msg.env_steps = self.evaluations, self.env_steps
        msg.cached_envs = sum(e.cached_envs for e in self.evaluators.values())
        self.pub_status.publish(msg)

    def on_batch(self, msg) -> None:
        if msg.evaluator_id != self.evaluator_id:
            return
        problem = self.validate(msg)
        if problem:
            self.get_logger().error(f"lease {msg.lease_id} rejected: {problem}")
            return
        self.queue.append(msg)

    @staticmethod
    def validate(msg) -> str:
        arch = from_field(msg.architecture, np.uint32)
        n = len(msg.individual_ids)
        if msg.task not in COMPLEXITY:
            return f"unknown task {msg.task!r}"
        if arch.size < 2 or n == 0:
            return f"bad architecture {arch.tolist()} or no individuals"
        if len(msg.parameters) != n * param_count(arch):
            return f"{len(msg.parameters)} parameters for {n} x {param_count(arch)}"
        if msg.goals == "random" and len(msg.episode_seeds) != msg.episodes:
            return f"{len(msg.episode_seeds)} episode seeds for {msg.episodes} episodes"
        return ""

    def evaluator_for(self, msg) -> TaskEvaluator:
        settings = EvalSettings(
            episodes=msg.episodes, steps=msg.steps, goals=msg.goals, seed=msg.seed, activation=msg.activation,
            early_success_bonus=float_or_none(msg.early_success_bonus),
        )
        key = tuple(sorted(vars(settings).items()))
        if key not in self.evaluators:
            self.evaluators[key] = TaskEvaluator(settings, fast=self.fast_env)
        return self.evaluators[key]

    def step(self) -> None:
        """Evaluate one individual per call, so heartbeats and new batches are served in between."""
        if self.current is None:
            if not self.queue:
                return
            msg = self.queue.popleft()
            arch = tuple(int(a) for a in from_field(msg.architecture, np.uint32))
            params = from_field(msg.parameters, np.float32).reshape(len(msg.individual_ids), param_count(arch))
            self.current = (msg, self.evaluator_for(msg), arch, params, [], time.perf_counter())
        msg, evaluator, arch, params, results, started = self.current
        seeds = [int(s) for s in msg.episode_seeds] or None
        result = evaluator.evaluate(msg.task, arch, params[len(results)], seeds)
        if result.error:
            self.get_logger().warning(f"individual {msg.individual_ids[len(results)]}: {result.error}")
        results.append(result)
        self.evaluations += 1
        self.env_steps += result.steps
        if len(results) == len(msg.individual_ids):
            self.reply(msg, results, time.perf_counter() - started)
            self.current = None

    def reply(self, msg, results, seconds: float) -> None:
        out = msg_types.FitnessBatch()
        out.run_id, out.generation, out.lease_id, out.evaluator_id = (
            msg.run_id, msg.generation, msg.lease_id, self.evaluator_id)
        out.individual_ids = msg.individual_ids
        out.fitness = to_field([r.fitness for r in results], np.float64)
        out.success = to_field([r.success for r in results], np.float32)
        out.steps = to_field([r.steps for r in results], np.uint32)
        out.episodes = msg.episodes
        padded = [list(r.returns) + [np.nan] * (msg.episodes - len(r.returns)) for r in results]
        out.episode_returns = to_field(np.asarray(padded, dtype=np.float64).ravel(), np.float64)
        out.errors = [r.error for r in results]
        out.seconds = seconds
        self.pub_fitness.publish(out)


def main(argv: list[str] | None = None) -> int:
    return run_node(EvaluatorNode, argv, slice_s=0.01)


if __name__ == "__main__":
    raise SystemExit(main())
