"""An evaluator node: takes the genotype batches addressed to it, runs them on Metaworld, returns fitness.

    python -m amfea_ros.nodes.evaluator --ros-args -p evaluator_id:=ws2-1

Any number can run, each its own process, on any host of the DDS domain; they announce themselves by heartbeat and
the evolver starts leasing them work on the evaluator process's own topic,
``amfea/evaluators/<id>/<instance>/genotypes`` (so each evaluator receives only its own leases, and a restarted one
none meant for its predecessor). The node is named ``evaluator_<id>``, unique on the graph. Envs are built on first
use per task and kept.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..envs import FAULT_FITNESS, EvalResult, EvalSettings, HeldOutJob, TaskEvaluator
from ..orchestration import auth
from ..orchestration.ownership import run_of
from ..orchestration.scheduler import validate_lease
from ..policy.mlp import param_count
from ..transport import names, qos
from ..transport.convert import from_field, to_field
from ..transport.messages import import_messages
from . import common
from .claims import RunBinding
from .common import Health, Interrupted, SuiteNode, declare_settings, run_node

msg_types, _ = import_messages()


@dataclass
class LeaseInProgress:
    """The lease being evaluated: one individual per :meth:`EvaluatorNode.step`, its results so far."""

    msg: object
    """The GenotypeBatch."""
    evaluator: TaskEvaluator | None
    """Its run's training evaluator (None for a held-out lease)."""
    architecture: tuple[int, ...]
    params: np.ndarray
    """One row of decoded parameters per individual."""
    started: float
    results: list[EvalResult] = field(default_factory=list)

    @property
    def done(self) -> bool:
        return len(self.results) == len(self.msg.individual_ids)

    def next_params(self) -> np.ndarray:
        return self.params[len(self.results)]


class EvaluatorNode(SuiteNode):
    def __init__(self) -> None:
        evaluator_id = evaluator_id_argument() or f"{socket.gethostname()}-{os.getpid()}"
        super().__init__(f"evaluator_{names.slug(evaluator_id)}")
        settings = declare_settings(self, "evaluator")
        p = settings.evaluator
        self.key = auth.given_key(p.key_file)  # KeyFileError (a ValueError): exit 2, saying how to give it
        self.fast_env = p.fast_env
        self.evaluator_id = p.evaluator_id or evaluator_id
        self.pub_fitness = self.create_publisher(msg_types.FitnessBatch, names.FITNESS, qos.WORK)
        self.pub_status = self.create_publisher(msg_types.EvaluatorStatus, names.EVALUATOR_STATUS, qos.STATUS)
        self.instance = names.new_instance()  # names this process's work topic (a restart gets another)
        self.create_subscription(msg_types.GenotypeBatch, names.genotypes(self.evaluator_id, self.instance),
                                 self.on_batch, qos.WORK)
        self.create_timer(p.heartbeat_period_s, self.heartbeat)
        self.heartbeat_period_s, self.last_beat = p.heartbeat_period_s, 0.0
        self.queue: deque = deque()
        self.current: LeaseInProgress | None = None
        self.evaluators: dict[tuple, TaskEvaluator] = {}
        self.evaluations = 0
        self.env_steps = 0
        self.max_queue, self.max_parameters = p.max_queue, p.max_parameters
        self.run_id = ""
        self.done_leases: set[tuple[str, int]] = set()  # (run#start, lease id): single use
        self.counter = 0
        self.health = Health(self, f"evaluator/{self.evaluator_id}")
        self.health.info.update(evaluator_id=self.evaluator_id, fast_env=self.fast_env)
        self.binding = RunBinding(self, settings.transport.claim_lease_s, self.key, self.health)
        self.heartbeat()
        self.get_logger().info(f"evaluator {self.evaluator_id} ready")

    @property
    def busy(self) -> bool:
        return self.current is not None or bool(self.queue)

    def work_in_hand(self) -> bool:
        """Whether a stop now interrupts a lease (exit 130/143) or finds the evaluator idle (exit 0)."""
        return self.busy

    def keep_alive(self) -> None:
        """Called from inside a long evaluation: a heartbeat when one is due (the spin loop is not running), and
        :class:`Interrupted` when a stop was requested, so that a stop never waits for an evaluation to end."""
        if common.STOP is not None:
            common.STOP.check()
        now = time.monotonic()
        if now - self.last_beat >= self.heartbeat_period_s:
            self.heartbeat()

    def heartbeat(self) -> None:
        self.last_beat = time.monotonic()
        msg = msg_types.EvaluatorStatus()
        msg.evaluator_id, msg.hostname, msg.pid = self.evaluator_id, socket.gethostname(), os.getpid()
        msg.instance = self.instance
        msg.state = "busy" if self.current is not None else "idle"
        msg.lease_id = self.current.msg.lease_id if self.current is not None else 0
        msg.evaluations, msg.env_steps = self.evaluations, self.env_steps
        msg.cached_envs = sum(e.cached_envs for e in self.evaluators.values())
        self.counter += 1
        msg.counter = self.counter
        self.pub_status.publish(auth.sign(msg, self.key))

    def on_batch(self, msg) -> None:
        if not auth.verify(msg, self.key):
            return self.health.reject("bad_mac", f"lease {msg.lease_id} claiming run {msg.run_id[:80]!r}")
        if (msg.run_id, msg.lease_id) in self.done_leases:
            return self.health.reject("replayed", f"lease {msg.lease_id} of run {msg.run_id[:80]!r} was done")
        if msg.evaluator_id != self.evaluator_id:  # only on a topic shared by two ids with the same slug
            return self.health.reject("not_addressed_here", f"lease {msg.lease_id} is for {msg.evaluator_id!r}")
        problem = self.validate(msg)
        if problem:
            return self.health.reject(problem[0], f"lease {msg.lease_id}: {problem[1]}")
        run = self.binding.current(run_of(msg.run_id))
        if run_of(msg.run_id) != run:
            return self.health.reject("foreign_run", f"lease {msg.lease_id} of run {msg.run_id[:80]!r}: this "
                                                     f"evaluator works for run {run[:80]!r}")
        if msg.run_id != self.run_id:
            if self.run_id:
                stale = [m for m in self.queue if m.run_id != msg.run_id]
                self.queue = deque(m for m in self.queue if m.run_id == msg.run_id)
                if stale:
                    self.health.count("dropped_stale_leases", len(stale))
                    self.get_logger().warning(f"new run {msg.run_id}: dropped {len(stale)} queued leases of "
                                              f"run {self.run_id}")
            self.run_id = msg.run_id
        if any(m.lease_id == msg.lease_id and m.run_id == msg.run_id for m in self.queue) or (
                self.current is not None and self.current.msg.lease_id == msg.lease_id
                and self.current.msg.run_id == msg.run_id):
            return self.health.reject("duplicate_lease", f"lease {msg.lease_id} is already queued")
        if len(self.queue) >= self.max_queue:
            return self.health.reject("queue_full", f"lease {msg.lease_id}: {len(self.queue)} leases queued")
        self.health.count("leases")
        self.queue.append(msg)

    def validate(self, msg) -> tuple[str, str] | None:
        return validate_lease(msg, self.max_parameters)

    def evaluator_for(self, msg) -> TaskEvaluator:
        settings = EvalSettings(
            episodes=msg.episodes, steps=msg.steps, goals=msg.goals, seed=msg.seed, activation=msg.activation,
            early_success_bonus=msg.early_success_bonus, early_success_bonus_form=msg.early_success_bonus_form,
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
            evaluator = None if msg.held_out_protocol else self.evaluator_for(msg)
            self.current = LeaseInProgress(msg, evaluator, arch, params, time.perf_counter())
        lease = self.current
        msg, results = lease.msg, lease.results
        try:
            if msg.held_out_protocol:
                result = held_out_result(msg, lease.architecture, lease.next_params(), self.keep_alive, self.fast_env)
            else:
                seeds = [int(s) for s in msg.episode_seeds] or None
                individual = int(msg.individual_ids[len(results)])
                result = lease.evaluator.evaluate(msg.task, lease.architecture, lease.next_params(), seeds,
                                                  self.keep_alive, individual)
        except Interrupted:  # stopping: the lease stays unanswered (the evolver gives it to another evaluator)
            self.get_logger().info(f"lease {msg.lease_id} interrupted by a stop request")
            return
        if result.error:
            self.health.count("faults")
            self.get_logger().warning(f"individual {msg.individual_ids[len(results)]} on {msg.task}: "
                                      f"{result.error}; fitness {result.fitness} (fault)")
        results.append(result)
        self.evaluations += 1
        self.env_steps += result.steps
        self.health.info.update(evaluations=self.evaluations, env_steps=self.env_steps)
        if lease.done:
            seconds = time.perf_counter() - lease.started
            self.reply(msg, results, seconds)
            self.current = None
            self.get_logger().info(f"lease {msg.lease_id} (generation {msg.generation}, {msg.task}): "
                                   f"{len(results)} individuals in {seconds:.2f} s")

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
        self.done_leases.add((msg.run_id, msg.lease_id))
        self.pub_fitness.publish(auth.sign(out, self.key))


def held_out_result(msg, arch: tuple[int, ...], params: np.ndarray, tick, fast: bool) -> EvalResult:
    """A held-out lease's policy judged by Metaworld's own evaluation (fitness: its mean return)."""
    job = HeldOutJob(int(msg.task_index), msg.held_out_protocol, msg.task, int(msg.seed), arch, params,
                     msg.activation, int(msg.episodes), fast)
    try:
        r = job.run(tick)
    except Exception as exc:  # a fault of the env must not take the evaluator down
        return EvalResult(FAULT_FITNESS, 0.0, 0, [], 0.0, f"{type(exc).__name__}: {exc}")
    return EvalResult(r.mean_return, r.success, r.steps, [], r.seconds)


def evaluator_id_argument(argv: list[str] | None = None) -> str:
    """The ``evaluator_id`` given on the command line (``-p evaluator_id:=...``), read before the node exists, because
    the node's name is made from it; a parameter file's value is read by the node itself."""
    args = list(sys.argv if argv is None else argv)
    for i, arg in enumerate(args[:-1]):
        if arg in ("-p", "--param") and args[i + 1].startswith("evaluator_id:="):
            return args[i + 1].split(":=", 1)[1].strip("'\"")
    return ""


def main(argv: list[str] | None = None) -> int:
    return run_node(EvaluatorNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
