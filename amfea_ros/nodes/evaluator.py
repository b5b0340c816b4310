"""An evaluator node: takes the genotype batches addressed to it, runs them on Metaworld, returns fitness.

    python -m amfea_ros.nodes.evaluator --ros-args -p evaluator_id:=ws2-1 -p workers:=16

Any number can run, each its own process, on any host of the DDS domain; they announce themselves by heartbeat and
the evolver starts leasing them work on the evaluator process's own topic,
``amfea/evaluators/<id>/<instance>/genotypes`` (so each evaluator receives only its own leases, and a restarted one
none meant for its predecessor). The node is named ``evaluator_<id>``, unique on the graph.

One evaluator serves a whole host: with ``workers`` W (default: one per core) its leases' individuals run on W worker
processes (:mod:`amfea_ros.envs.workers`), which are not DDS participants; it announces W in its heartbeats and the
evolver leases it work in proportion. The node's own loop only takes leases, hands out jobs and answers, so its
heartbeats go on while envs are built and every worker is busy; a worker that dies mid-episode is replaced and its
individual runs again. ``workers`` 0 evaluates in the node's own process, one individual per loop turn. What a lease
becomes and how its answer is assembled is :class:`amfea_ros.orchestration.intake.LeaseIntake`, without ROS.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path

import numpy as np
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn

from ..envs.workers import LocalEvaluators, SimulatedWorkers, WorkerProcesses
from ..orchestration import auth
from ..orchestration.intake import LeaseIntake
from ..orchestration.timing import Gaps
from ..transport import names, qos
from ..transport.convert import from_field, to_field
from ..transport.messages import import_messages
from . import common
from .claims import RunBinding
from .common import Health, Interrupted, SuiteNode, declare_settings, run_node

msg_types, _ = import_messages()


class EvaluatorNode(LifecycleNodeMixin, SuiteNode):
    """A managed (lifecycle) node: active, it beats and takes leases; ``ros2 lifecycle set <node> deactivate`` takes
    it out of the run (its leases dropped, its heartbeats stopped: the evolver leases the work again once it counts
    it gone), ``activate`` brings it back. It configures and activates itself at start."""

    def __init__(self) -> None:
        evaluator_id = evaluator_id_argument() or f"{socket.gethostname()}-{os.getpid()}"
        SuiteNode.__init__(self, f"evaluator_{names.slug(evaluator_id)}")  # rclpy's Node
        LifecycleNodeMixin.__init__(self)
        self.taking = False  # active: heartbeats and leases
        settings = declare_settings(self, "evaluator")
        p = settings.evaluator
        self.key = auth.given_key(p.key_file)  # KeyFileError (a ValueError): exit 2, saying how to give it
        self.fast_env = p.fast_env
        self.evaluator_id = p.evaluator_id or evaluator_id
        self.pool: WorkerProcesses | SimulatedWorkers | None = None
        self.local = LocalEvaluators(self.fast_env)
        self.pub_fitness = self.create_publisher(msg_types.FitnessBatch, names.FITNESS, qos.WORK)
        self.pub_status = self.create_publisher(msg_types.EvaluatorStatus, names.EVALUATOR_STATUS, qos.STATUS)
        self.instance, self.sub_work = "", None  # the work topic, made on activation (open_work_topic)
        self.create_timer(p.heartbeat_period_s, self.heartbeat)
        self.heartbeat_period_s, self.last_beat = p.heartbeat_period_s, 0.0
        self.evaluations = 0
        self.answered_run = ""  # the run whose first answer was logged
        self.env_steps = 0
        self.episode_seconds, self.jobs_run = 0.0, 0  # every job's own clock, summed over workers (EPISODE_LINE)
        self.counter = 0
        self.health = Health(self, f"evaluator/{self.evaluator_id}")
        self.binding = RunBinding(self, settings.transport.claim_lease_s, self.key, self.health)
        workers = (os.cpu_count() or 1) if p.workers == -1 else p.workers
        self.simulation_log, self.received = p.simulation_log, []  # (benchmarks only)
        self.beats = Gaps()  # between two of its heartbeats as sent: late where its own loop was held up
        if p.simulated_episode_s > 0 or workers > 0:  # a completed job wakes the spin loop at once
            wake = self.create_guard_condition(lambda: None).trigger
            self.pool = (SimulatedWorkers(max(1, workers), p.simulated_episode_s, wake=wake)
                         if p.simulated_episode_s > 0 else WorkerProcesses(workers, fast=self.fast_env, wake=wake))
        self.intake = LeaseIntake(self.evaluator_id, p.max_queue, p.max_parameters, bound_run=self.binding.current,
                                  fast=self.fast_env, workers=self.workers, on_stale=self.dropped_stale,
                                  park_s=settings.transport.claim_lease_s)
        self.health.info.update(evaluator_id=self.evaluator_id, fast_env=self.fast_env, workers=self.workers)
        self.get_logger().info(f"evaluator {self.evaluator_id} ready, "
                               f"{f'{workers} worker processes' if self.pool else 'evaluating in process'}")

    def configure(self) -> None:
        """Through the lifecycle's configure and activate transitions at start, as a launch would."""
        for transition in (self.trigger_configure, self.trigger_activate):
            if transition() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError(f"lifecycle transition {transition.__name__} failed")

    def open_work_topic(self) -> None:
        """A work topic of a new instance token (a restart's, as the evolver sees it: the leases it sent to the
        previous one go back to its queue at once, even when this evaluator comes back within its timeout)."""
        if self.sub_work is not None:
            self.destroy_subscription(self.sub_work)
        self.instance = names.new_instance()
        self.sub_work = self.create_subscription(msg_types.GenotypeBatch,
                                                 names.work_topic(self.evaluator_id, self.instance), self.on_batch,
                                                 qos.WORK)

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.open_work_topic()
        self.taking = True
        self.heartbeat()
        self.get_logger().info("active: beating, open to work")
        return super().on_activate(state)

    def leave(self) -> int:
        """Out of the run: no heartbeat, no lease taken, the leases held dropped unanswered (how many)."""
        self.taking = False
        dropped = self.intake.withdraw()
        if self.pool is not None:  # what no worker runs yet: a worker's job in hand runs on, its result unwanted
            self.pool.drop_waiting()
        self.health.count("withdrawn_leases", dropped)
        return dropped

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        dropped = self.leave()
        self.get_logger().info(f"inactive: {dropped} leases dropped and no heartbeat, so the evolver leases their "
                               "work again once it counts this evaluator gone; activate to come back")
        return super().on_deactivate(state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        """``ros2 lifecycle set <node> shutdown`` (from any state): out of the run, and the process ends."""
        self.leave()
        self.finished = True
        return super().on_shutdown(state)

    @property
    def workers(self) -> int:
        """Individuals this evaluator runs at once (1 in process)."""
        return self.pool.count if self.pool is not None else 1

    @property
    def busy(self) -> bool:
        """In process, work in hand makes the loop poll; with workers it waits, woken by each result."""
        return self.pool is None and self.intake.busy

    def work_in_hand(self) -> bool:
        """Whether a stop now interrupts a lease (exit 130/143) or finds the evaluator idle (exit 0)."""
        return self.intake.busy

    def keep_alive(self) -> None:
        """Called from inside a long in-process evaluation: a heartbeat when one is due (the spin loop is not
        running), and :class:`Interrupted` when a stop was requested, so that a stop never waits for an evaluation
        to end."""
        if common.STOP is not None:
            common.STOP.check()
        now = time.monotonic()
        if now - self.last_beat >= self.heartbeat_period_s:
            self.heartbeat()

    def heartbeat(self) -> None:
        if not self.taking:  # inactive: silent, so the evolver counts it gone
            return
        self.last_beat = time.monotonic()
        self.beats.event("sent", self.last_beat)
        msg = msg_types.EvaluatorStatus()
        msg.evaluator_id, msg.hostname, msg.pid = self.evaluator_id, socket.gethostname(), os.getpid()
        msg.instance = self.instance
        msg.state = "busy" if self.intake.active else "idle"
        msg.lease_id = self.intake.current_lease
        msg.evaluations, msg.env_steps = self.evaluations, self.env_steps
        msg.cached_envs = (self.pool or self.local).cached_envs
        msg.workers = self.workers
        msg.busy_workers = self.pool.busy if self.pool is not None else int(bool(self.intake.active))
        self.counter += 1
        msg.counter = self.counter
        self.pub_status.publish(auth.sign(msg, self.key))

    def on_batch(self, msg) -> None:
        if not auth.verify(msg, self.key):
            return self.health.reject("bad_mac", f"lease {msg.lease_id} claiming run {msg.run_id[:80]!r}")
        if not self.taking:
            return self.health.reject("inactive", f"lease {msg.lease_id}: this evaluator is not active")
        problem = self.intake.offer(msg)
        if problem:
            return self.health.reject(*problem)
        self.health.count("leases")
        if self.simulation_log:
            self.received.append((time.time(), len(msg.parameters) * 4))

    def dropped_stale(self, count: int, text: str) -> None:
        self.health.count("dropped_stale_leases", count)
        self.get_logger().warning(text)

    def step(self) -> None:
        """In process: one individual per call, so heartbeats and new batches are served in between. With workers:
        take what they finished, give every free worker a job, answer the leases that are complete."""
        if self.pool is None:
            job = self.intake.next_job()
            if job is not None:
                try:
                    self.record_result(job.ticket, self.local.run(job, self.keep_alive))
                except Interrupted:  # stopping: the lease stays unanswered (the evolver gives it to another)
                    self.intake.give_back(job)
                    self.get_logger().info(f"lease {job.ticket[1]} interrupted by a stop request")
                    return
        else:
            done, lost = self.pool.collect()
            for ticket, result in done:
                self.record_result(ticket, result)
            for job in lost:
                self.health.count("worker_restarts")
                self.get_logger().warning(f"a worker died evaluating lease {job.ticket[1]}, row {job.ticket[2]} "
                                          f"({job.ticket[4]} episodes from {job.ticket[3]}): replaced, and its "
                                          "episodes run again")
                self.intake.give_back(job)
            # only a job the workers take now is taken from the intake (a lease's clock starts with its first job)
            while (room := self.pool.room()) and (job := self.intake.next_job(room)) is not None:
                if not self.pool.submit(job):  # its worker died just now
                    self.intake.give_back(job)
                    break
        # the individuals a lease has complete, together at most every heartbeat period, the rest at its end
        for answer in self.intake.answers(self.heartbeat_period_s):
            self.evaluations += len(answer.results)  # individuals (a job may be a chunk of one's episodes)
            self.health.info.update(evaluations=self.evaluations)
            self.reply(answer)

    def record_result(self, ticket: tuple, result) -> None:
        self.episode_seconds += result.seconds  # run, whether or not its lease still wants it
        self.jobs_run += 1
        if not self.intake.record(ticket, result):
            return
        if result.error:
            self.health.count("faults")
            self.get_logger().warning(f"lease {ticket[1]}, row {ticket[2]}: {result.error}; fitness "
                                      f"{result.fitness} (fault)")
        self.env_steps += result.steps
        self.health.info.update(env_steps=self.env_steps)

    def reply(self, answer) -> None:
        """A FitnessBatch of some or all of a lease's individuals (:class:`~amfea_ros.orchestration.intake.Answer`)."""
        msg, results = answer.msg, answer.results
        out = msg_types.FitnessBatch()
        out.run_id, out.generation, out.lease_id, out.evaluator_id = (
            msg.run_id, msg.generation, msg.lease_id, self.evaluator_id)
        out.individual_ids = to_field(from_field(msg.individual_ids, np.uint64)[answer.rows], np.uint64)
        out.fitness = to_field([r.fitness for r in results], np.float64)
        out.success = to_field([r.success for r in results], np.float32)
        out.steps = to_field([r.steps for r in results], np.uint32)
        out.episodes = msg.episodes
        padded = [list(r.returns) + [np.nan] * (msg.episodes - len(r.returns)) for r in results]
        out.episode_returns = to_field(np.asarray(padded, dtype=np.float64).ravel(), np.float64)
        out.errors = [r.error for r in results]
        out.seconds = answer.seconds
        self.pub_fitness.publish(auth.sign(out, self.key))
        if msg.run_id != self.answered_run:  # at work for a run: said once, at its first answer
            self.answered_run = msg.run_id
            self.get_logger().info(f"at work for run {msg.run_id}: lease {msg.lease_id} answered")
        # debug: a line an answer, tens a second on a busy host, and rclpy's logger looks up its caller's source
        # for each line it writes (--ros-args --log-level debug shows them)
        self.get_logger().debug(f"lease {msg.lease_id} (generation {msg.generation}, {', '.join(msg.tasks)}): "
                               f"{len(results)} of {len(msg.individual_ids)} individuals answered, "
                               f"{answer.seconds:.2f} s")

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
        self.get_logger().info(common.EPISODE_LINE.format(seconds=self.episode_seconds, jobs=self.jobs_run))
        if self.simulation_log and isinstance(self.pool, SimulatedWorkers):
            Path(self.simulation_log).write_text(json.dumps({
                "evaluator_id": self.evaluator_id, "workers": self.pool.count, "intervals": self.pool.intervals,
                "leases": self.received, "heartbeat_gaps": self.beats.summary()}))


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
