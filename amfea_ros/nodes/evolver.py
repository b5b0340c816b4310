"""The evolver node: pumps the core's ask/tell, leases genotypes to evaluators, publishes RMP, stats, best policies.

    python -m amfea_ros.nodes.evolver --ros-args --params-file amfea_ros/config/amfea.yaml -p generations:=20
"""

from __future__ import annotations

import json
import socket
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String

from ..core.algorithm import TellError
from ..envs.metaworld_env import episode_seeds
from ..runner import CHECKPOINT_NAME, config_from_settings, start_run, write_summary
from ..transport import qos
from ..transport.convert import from_field, optional_float, to_field
from ..transport.interfaces import import_messages
from .common import Health, run_node

msg_types, _ = import_messages()

PARAMETERS = {
    "tasks": "MT10",
    "goals": "fixed",
    "pop_per_task": 60,
    "generations": 100,
    "episodes": 1,
    "steps": 150,
    "seed": 0,
    "variant": "adaptive",
    "sbx_variant": "authors",
    "init_weight_scale": 0.1,
    "shared_layers": -1,
    "activation": "tanh",
    "early_success_bonus": -1.0,
    "output_dir": "runs/ros",
    "checkpoint_every": 10,
    "resume": False,
    "lease_size": 8,
    "leases_per_evaluator": 2,
    "lease_timeout_s": 120.0,
    "evaluator_timeout_s": 5.0,
    "linger_s": 2.0,
}
"""Every parameter of the node with its default (documented in docs/ros_api.md)."""


@dataclass
class Lease:
    lease_id: int
    evaluator_id: str
    individual_ids: list[int]
    sent_at: float
    generation: int = 0


@dataclass
class Counters:
    accepted: int = 0
    by_evaluator: dict[str, int] = field(default_factory=dict)
    reassigned: int = 0


def check_reply(msg, run_id: str, leases: dict, evaluators, finished) -> tuple[str, str] | None:
    """``(reason, explanation)`` when a FitnessBatch cannot be taken, else None. Never raises; a rejected reply
    changes nothing (its lease stays out until answered properly, timed out or its evaluator vanishes)."""
    if msg.run_id != run_id:
        return "foreign_run", f"result for run {msg.run_id[:80]!r} ignored"
    if msg.lease_id in finished:
        return "duplicate", f"second reply for lease {msg.lease_id} (from {msg.evaluator_id[:80]!r}) ignored"
    lease = leases.get(msg.lease_id)
    if lease is None:
        return "unknown_lease", f"result for unknown or withdrawn lease {msg.lease_id} ignored"
    if msg.evaluator_id != lease.evaluator_id:
        if msg.evaluator_id not in evaluators:
            return "unknown_evaluator", (f"lease {msg.lease_id}: reply from unknown evaluator "
                                         f"{msg.evaluator_id[:80]!r}")
        return "wrong_evaluator", f"lease {msg.lease_id} belongs to {lease.evaluator_id}, not {msg.evaluator_id}"
    if msg.generation != lease.generation:
        return "stale_generation", (f"lease {msg.lease_id}: reply for generation {msg.generation}, "
                                    f"leased in {lease.generation}")
    n = len(lease.individual_ids)
    lengths = (len(msg.individual_ids), len(msg.fitness), len(msg.success), len(msg.steps), len(msg.errors))
    if any(length != n for length in lengths):
        return "wrong_length", f"lease {msg.lease_id}: lengths {lengths} for {n} individuals"
    ids = from_field(msg.individual_ids, np.uint64).astype(np.int64)
    if sorted(ids.tolist()) != sorted(lease.individual_ids):
        return "wrong_ids", f"lease {msg.lease_id}: ids {ids.tolist()[:10]} are not the leased ones"
    fitness = from_field(msg.fitness, np.float64)
    if not np.all(np.isfinite(fitness)):
        return "non_finite", f"lease {msg.lease_id}: NaN/Inf fitness"
    success = from_field(msg.success, np.float32)
    if not np.all((success >= 0) & (success <= 1)):
        return "bad_success", f"lease {msg.lease_id}: success outside [0, 1]: {success.tolist()[:10]}"
    return None


class EvolverNode(Node):
    def __init__(self) -> None:
        super().__init__("evolver")
        p = {name: self.declare_parameter(name, default).value for name, default in PARAMETERS.items()}
        self.p = p
        self.cfg = config_from_settings(p)
        self.engine, self.log = start_run(self.cfg)
        out = Path(self.cfg.output_dir)
        self.run_id = f"{socket.gethostname()}-{p['seed']}-{int(time.time())}"
        self.pub_genotypes = self.create_publisher(msg_types.GenotypeBatch, "/amfea/genotypes", qos.WORK)
        self.pub_rmp = self.create_publisher(Float32MultiArray, "/amfea/rmp", qos.LATCHED)
        self.pub_tasks = self.create_publisher(String, "/amfea/tasks", qos.LATCHED)
        self.pub_stats = self.create_publisher(String, "/amfea/generation_stats", qos.LATCHED)
        # One latched writer per task on the same topic: each keeps its task's latest best for late subscribers.
        self.pub_best = [
            self.create_publisher(msg_types.BestPolicy, "/amfea/best_policy", qos.LATCHED) for _ in self.cfg.tasks
        ]
        self.create_subscription(msg_types.FitnessBatch, "/amfea/fitness", self.on_fitness, qos.WORK)
        self.create_subscription(msg_types.EvaluatorStatus, "/amfea/evaluator_status", self.on_status, qos.STATUS)
        self.evaluators: dict[str, float] = {}
        self.evaluator_pids: dict[str, tuple[str, int]] = {}
        self.leases: dict[int, Lease] = {}
        self.unleased: deque[int] = deque()
        self.next_lease = 1
        self.counters = Counters()
        self.health = Health(self, "evolver")
        self.finished_leases: deque[int] = deque(maxlen=10_000)  # recent completed leases: replies again = duplicate
        self.best_published: list[tuple[int, float] | None] = [None] * len(self.cfg.tasks)
        self.generation_started = time.perf_counter()
        self.ask_time = 0.0
        self.finished = False
        self.exit_code = 0
        self.done_at: float | None = None
        self.pub_tasks.publish(String(data=",".join(self.cfg.tasks)))
        if self.engine.population is not None:  # resumed: publish the state we continue from
            self.publish_state(None)
        self.get_logger().info(
            f"{len(self.cfg.tasks)} tasks, P_k={p['pop_per_task']}, {p['generations']} generations, "
            f"genotype {self.engine.space.dim} genes; output in {out}"
            + (f"; resumed at generation {self.engine.generation}" if p["resume"] else "")
        )

    # -- evaluators ---------------------------------------------------------------------------------------------------
    def on_status(self, msg) -> None:
        if not msg.evaluator_id or len(msg.evaluator_id) > 256:
            return self._reject("bad_heartbeat", f"heartbeat with evaluator id {msg.evaluator_id[:40]!r}")
        known = self.evaluator_pids.get(msg.evaluator_id)
        if msg.evaluator_id not in self.evaluators:
            self.get_logger().info(f"evaluator {msg.evaluator_id} joined (pid {msg.pid} on {msg.hostname})")
        elif known is not None and known != (msg.hostname, msg.pid):
            # the same id from a new process: whatever the old one held is gone with it
            self.withdraw(msg.evaluator_id, f"restarted (pid {known[1]} -> {msg.pid})")
        self.evaluators[msg.evaluator_id] = time.monotonic()
        self.evaluator_pids[msg.evaluator_id] = (msg.hostname, msg.pid)

    def withdraw(self, evaluator_id: str, why: str) -> None:
        """Put every lease of ``evaluator_id`` back in the queue."""
        for lease in [le for le in self.leases.values() if le.evaluator_id == evaluator_id]:
            self.requeue(lease, f"of {evaluator_id} withdrawn: evaluator {why}")

    def requeue(self, lease: Lease, why: str) -> None:
        del self.leases[lease.lease_id]
        back = [i for i in lease.individual_ids if self.engine.pending(i)]
        self.unleased.extendleft(reversed(back))
        self.counters.reassigned += len(back)
        self.get_logger().warning(f"lease {lease.lease_id} {why}: {len(back)} individuals back in the queue")

    def expire(self) -> None:
        """Take work back from evaluators that went silent and from leases that ran past their timeout."""
        now = time.monotonic()
        for ev, seen in list(self.evaluators.items()):
            if now - seen > self.p["evaluator_timeout_s"]:
                del self.evaluators[ev]
                self.get_logger().warning(f"evaluator {ev} vanished (no heartbeat for {now - seen:.1f} s)")
        for lease in list(self.leases.values()):
            if lease.evaluator_id not in self.evaluators:
                self.requeue(lease, f"of {lease.evaluator_id} lost: the evaluator vanished")
            elif now - lease.sent_at > self.p["lease_timeout_s"]:
                self.requeue(lease, f"of {lease.evaluator_id} timed out after {self.p['lease_timeout_s']} s")

    def assign(self) -> None:
        if not self.unleased:
            return
        busy: dict[str, int] = {}
        for lease in self.leases.values():
            busy[lease.evaluator_id] = busy.get(lease.evaluator_id, 0) + 1
        for ev in sorted(self.evaluators, key=lambda e: busy.get(e, 0)):
            while self.unleased and busy.get(ev, 0) < self.p["leases_per_evaluator"]:
                self.send_lease(ev)
                busy[ev] = busy.get(ev, 0) + 1

    def send_lease(self, evaluator_id: str) -> None:
        engine, cfg = self.engine, self.cfg
        first = self.unleased[0]
        task = engine.skill_factor(first)
        ids = []
        # One task per lease: take queued individuals of that task, keeping the others' order.
        rest = deque()
        # Leases shrink as the queue drains, so the generation's tail is spread over every evaluator instead of
        # leaving one to finish a full lease while the others idle.
        slots = max(1, self.p["leases_per_evaluator"] * max(1, len(self.evaluators)))
        size = max(1, min(self.p["lease_size"], -(-len(self.unleased) // slots)))
        while self.unleased and len(ids) < size:
            i = self.unleased.popleft()
            (ids if engine.skill_factor(i) == task else rest).append(i)
        self.unleased.extendleft(reversed(rest))
        ev = cfg.evaluation
        gen = engine.generation + (1 if engine.population is not None else 0)
        msg = msg_types.GenotypeBatch()
        msg.run_id, msg.generation, msg.lease_id, msg.evaluator_id = self.run_id, gen, self.next_lease, evaluator_id
        msg.task_index, msg.task = task, cfg.tasks[task]
        msg.architecture = to_field(engine.space.architectures[task], np.uint32)
        msg.activation = ev.activation
        msg.individual_ids = to_field(ids, np.uint64)
        msg.parameters = to_field(np.concatenate([engine.decode(i) for i in ids]), np.float32)
        msg.episodes, msg.steps, msg.goals, msg.seed = ev.episodes, ev.steps, ev.goals, ev.seed
        seeds = episode_seeds(ev.seed, gen, ev.episodes) if ev.goals == "random" else []
        msg.episode_seeds = to_field(seeds, np.uint64)
        msg.early_success_bonus = optional_float(ev.early_success_bonus)
        self.leases[self.next_lease] = Lease(self.next_lease, evaluator_id, ids, time.monotonic(), gen)
        self.next_lease += 1
        self.pub_genotypes.publish(msg)

    # -- results ------------------------------------------------------------------------------------------------------
    def on_fitness(self, msg) -> None:
        problem = self.check_fitness(msg)
        if problem:
            return self._reject(*problem)
        ids = from_field(msg.individual_ids, np.uint64).astype(np.int64)
        fitness = from_field(msg.fitness, np.float64)
        success = from_field(msg.success, np.float32)
        steps = from_field(msg.steps, np.uint32)
        t0 = time.perf_counter()
        try:
            records = self.engine.tell(ids, fitness, success, steps)  # selection and RMP update when complete
        except TellError as exc:
            return self._reject("invalid", f"lease {msg.lease_id} rejected: {exc}")
        tell_time = time.perf_counter() - t0
        del self.leases[msg.lease_id]
        self.finished_leases.append(msg.lease_id)
        faults = sum(1 for e in msg.errors if e)
        if faults:
            self.health.count("faults", faults)
            self.get_logger().warning(f"lease {msg.lease_id} from {msg.evaluator_id}: {faults} individuals faulted "
                                      f"({next(e for e in msg.errors if e)[:200]}); they keep the fault fitness")
        self.counters.accepted += ids.size
        self.counters.by_evaluator[msg.evaluator_id] = self.counters.by_evaluator.get(msg.evaluator_id, 0) + ids.size
        for record in records:
            self.complete(record, tell_time)

    def check_fitness(self, msg) -> tuple[str, str] | None:
        return check_reply(msg, self.run_id, self.leases, self.evaluators, self.finished_leases)

    def _reject(self, reason: str, text: str) -> None:
        self.health.reject(reason, text)

    # -- generations --------------------------------------------------------------------------------------------------
    def step(self) -> None:
        if self.finished:
            return
        if self.engine.done:
            self.finish()
            return
        self.expire()
        if not self.unleased and not self.leases:
            t0 = time.perf_counter()
            requests = self.engine.ask()  # builds the next offspring (operators)
            self.ask_time = time.perf_counter() - t0
            self.generation_started = time.perf_counter()
            self.unleased.extend(r.individual_id for r in requests)
        self.assign()

    def complete(self, record: dict, tell_time: float) -> None:
        record["train_time"] = self.ask_time + tell_time
        record["eval_time"] = time.perf_counter() - self.generation_started - tell_time
        record["evaluators"] = len(self.evaluators)
        record["reassigned"] = self.counters.reassigned
        record["rejected"] = self.health.rejected
        record["evaluations_by_evaluator"] = dict(self.counters.by_evaluator)
        self.log.append(record)
        g = record["generation"]
        self.health.info.update(generation=g, evaluators=len(self.evaluators), accepted=self.counters.accepted,
                                reassigned=self.counters.reassigned)
        if g % self.cfg.checkpoint_every == 0 or self.engine.done:
            self.engine.save(Path(self.cfg.output_dir) / CHECKPOINT_NAME)
        self.publish_state(record)
        self.get_logger().info(
            f"generation {g}: mean best success {np.mean(record['best_success']):.2f}, "
            f"{record['env_steps'] / max(record['eval_time'], 1e-9):.0f} env steps/s, {len(self.evaluators)} evaluators"
        )

    def publish_state(self, record: dict | None) -> None:
        engine = self.engine
        rmp = engine.rmp.astype(np.float32)
        k, _, layers = rmp.shape
        msg = Float32MultiArray()
        msg.layout.dim = [
            MultiArrayDimension(label="task", size=k, stride=k * k * layers),
            MultiArrayDimension(label="mate_task", size=k, stride=k * layers),
            MultiArrayDimension(label="layer", size=layers, stride=layers),
        ]
        msg.data = to_field(rmp.ravel(), np.float32)
        self.pub_rmp.publish(msg)
        if record is not None:
            stats = {key: record[key] for key in (
                "generation", "tasks", "best_fitness", "median_fitness", "best_success", "success_rate",
                "evaluations", "env_steps", "env_steps_total", "train_time", "eval_time", "evaluators",
                "reassigned", "rejected")}
            stats["env_steps_per_s"] = record["env_steps"] / max(record["eval_time"], 1e-9)
            self.pub_stats.publish(String(data=json.dumps(stats)))
        for task in range(engine.num_tasks):
            best = engine.best(task)
            key = (best["individual_id"], best["fitness"])
            if self.best_published[task] == key:
                continue
            self.best_published[task] = key
            out = msg_types.BestPolicy()
            out.run_id, out.task_index, out.task = self.run_id, task, self.cfg.tasks[task]
            out.architecture = to_field(engine.space.architectures[task], np.uint32)
            out.activation = self.cfg.evaluation.activation
            out.parameters = to_field(best["params"], np.float32)
            out.fitness, out.success = best["fitness"], best["success"]
            out.generation, out.individual_id = engine.generation, best["individual_id"]
            self.pub_best[task].publish(out)

    def close(self) -> None:
        """On a stop request: checkpoint where the run stands, mid-generation included (results already in are
        kept; a resumed run leases only what is still pending)."""
        if not self.engine.done:
            self.engine.save(Path(self.cfg.output_dir) / CHECKPOINT_NAME)
            self.get_logger().info(f"stopped: checkpoint at generation {self.engine.generation} "
                                   f"({sum(1 for _ in self.engine.ask())} individuals still pending)")

    def finish(self) -> None:
        if self.done_at is None:
            self.done_at = time.monotonic()
            write_summary(self.engine, self.cfg, rejected=self.health.rejected,
                          evaluations_by_evaluator=self.counters.by_evaluator, reassigned=self.counters.reassigned)
            self.get_logger().info(f"run complete after {self.engine.generation} generations; results in "
                                   f"{self.cfg.output_dir}")
        if time.monotonic() - self.done_at >= self.p["linger_s"]:
            self.finished = True


def main(argv: list[str] | None = None) -> int:
    return run_node(EvolverNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())


