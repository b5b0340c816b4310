"""The evolver node: pumps the engine's ask/tell through the scheduler's leases, and publishes the run's state.

    python -m amfea_ros.nodes.evolver --ros-args --params-file amfea_ros/config/amfea.yaml -p generations:=20

Parameters: the run, space, algorithm, evaluation and transport settings of :mod:`amfea_ros.settings` (read-only
but the transport ones, which apply at once when set). Topics and QoS: docs/ros_api.md.
"""

from __future__ import annotations

import os
import secrets
import socket
import time
from pathlib import Path

from std_msgs.msg import Float32MultiArray, String

from ..envs.engines import new_engine
from ..orchestration import auth
from ..orchestration.jobs import AfterGeneration, training_seeds
from ..orchestration.locks import Locked, namespace_lock
from ..orchestration.ownership import Claim
from ..orchestration.rundir import READY, RunDirectory, new_run_id, peek_identity, recorded_settings
from ..orchestration.rundir import claim as claim_folder
from ..orchestration.scheduler import Scheduler
from ..runlog import progress_line
from ..settings import NODE_SETTINGS, SPECS
from ..transport import messages, names, qos
from .claims import WAY_OUT, NamespaceClaim, given_parameters, refusal
from .common import Health, SuiteNode, declare_settings, run_node
from .rmp_image import RmpImage

msg_types, _ = messages.import_messages()
STALL_S = 1.0
"""A gap between two turns of the evolver's loop longer than this is a stall of its own (Scheduler.stalled)."""


class EvolverNode(SuiteNode):
    def __init__(self) -> None:
        super().__init__("evolver")
        self.settings = declare_settings(self, "evolver", on_change=self.on_settings)
        self.stop_reason: str | None = None
        # what close() reads, set before anything that can fail: a constructor that stops half-way closes cleanly
        self.rundir = self.engine = self.scheduler = self.rmp_image = None
        self.after: AfterGeneration | None = None  # the evaluations a generation's record waits for
        self.after_started = 0.0  # when its current phase was queued
        self.last_step = time.monotonic()  # the loop's last turn (a longer gap is a stall: Scheduler.stalled)
        self.summary_rejected: dict | None = None  # the rejections the final summary holds, once written
        self.done_at: float | None = None
        self.take_namespace_and_folder(given_parameters(self, "evolver"))  # before anything of the run is written
        self.engine = self.rundir.open(run_id=self.claim.own.run_id)
        if self.engine is None:
            self.engine = new_engine(self.rundir.settings)
        self.run_id = self.claim.own.wire_run_id
        self.health = Health(self, "evolver")
        self.scheduler = Scheduler(self.engine, self.settings.transport, self.run_id, log=self.log)
        tasks = self.engine.task_names
        # evaluator id -> the instance token of its process and the publisher of that process's work topic
        self.pub_work: dict[str, tuple[str, object]] = {}
        self.pub_rmp = self.create_publisher(Float32MultiArray, names.RMP, qos.LATCHED)
        self.rmp_image = RmpImage(self, tasks, self.settings.transport.rmp_image_period_s)
        self.pub_tasks = self.create_publisher(String, names.TASKS, qos.LATCHED)
        self.pub_stats = self.create_publisher(msg_types.GenerationStats, names.GENERATION_STATS, qos.LATCHED)
        # One latched writer per task on the shared topic (each keeps its task's latest best for late subscribers),
        # and one latched topic per task, which a plain `ros2 topic echo` reads without QoS flags.
        self.pub_best = [self.create_publisher(msg_types.BestPolicy, names.BEST_POLICY, qos.LATCHED) for _ in tasks]
        self.pub_best_task = [self.create_publisher(msg_types.BestPolicy,
                                                    names.best_policy(t, k, tasks.count(t) > 1), qos.LATCHED)
                              for k, t in enumerate(tasks)]
        self.create_subscription(msg_types.FitnessBatch, names.FITNESS, self.on_fitness, qos.WORK)
        self.create_subscription(msg_types.EvaluatorStatus, names.EVALUATOR_STATUS, self.on_status, qos.STATUS)
        self.best_published: list[tuple[int, float] | None] = [None] * len(tasks)
        # (evaluator id, instance) -> the last counter; kept for departed processes too, so that a replay of an old
        # process's heartbeat is refused instead of being taken for a restart
        self.heartbeat_counters: dict[tuple[str, str], int] = {}
        self.generation_started, self.ask_time = time.perf_counter(), 0.0
        self.finished, self.exit_code = False, 0
        self.last_evaluator_seen, self.last_warning = time.monotonic(), 0.0
        self.pub_tasks.publish(String(data=",".join(tasks)))
        if self.engine.population is not None:  # resumed: publish the state we continue from
            self.publish_state(None)
        redo = self.rundir.final_record_to_redo(self.engine)
        if redo is not None:  # a stop cut the final evaluation short: the evaluators do it now
            self.evaluate_then_log(redo)
        a = self.settings.algorithm
        resumed = self.rundir.start > 1
        self.get_logger().info(
            f"{len(tasks)} tasks, P_k={a.pop_per_task}, {a.generations} generations, genotype "
            f"{self.engine.space.dim} genes; run {self.rundir.run_id} (start {self.rundir.start}); output in "
            f"{self.rundir.path}" + (f"; resumed at generation {self.engine.generation}" if resumed else ""))
        self.get_logger().info(READY)  # launch_scripts/bringup.py starts the evaluators on this line

    def take_namespace_and_folder(self, given: frozenset[str]) -> None:
        """The host's lock of this (domain, namespace), the claim across hosts, then the run folder: each refusal a
        ValueError (exit 2) before anything of the run is written."""
        domain = names.domain_id()
        try:
            self.namespace_lock = namespace_lock(domain, self.get_namespace()).acquire(role="evolver")
        except Locked as exc:
            raise ValueError(f"{exc}: another evolver runs in this namespace; {WAY_OUT}") from None
        run = self.settings.run
        t = self.settings.transport
        out = Path(run.output_dir) if run.output_dir else None
        previous = peek_identity(out) if run.resume and out is not None else None
        run_id = previous["run_id"] if previous else new_run_id(self.settings)
        start = previous["starts"] + 1 if previous else 1
        tasks = (recorded_settings(out) if previous else self.settings).run.task_list
        self.key = self.run_key(out if previous else None)
        own = Claim(run_id=run_id, start=start, claimed_at=time.time(), host=socket.gethostname(),
                    pid=os.getpid(), token=secrets.token_hex(8), tasks=tuple(tasks))
        self.claim = NamespaceClaim(self, own, t.claim_lease_s, self.key)
        self.claim.settle(t.peer_check_s)
        settings, lock = claim_folder(self.settings, given)
        self.settings = settings
        self.rundir = RunDirectory(settings, lock)
        if auth.key_path(self.settings.evaluator.key_file) is None:  # the run's own key, in its folder (0600)
            auth.create_key(self.rundir.path / auth.KEY_NAME, self.key)

    def run_key(self, resumed: Path | None) -> bytes:
        """The key given (``key_file``, ``AMFEA_KEY_FILE``), else a resumed run's ``run.key``, else a new one (written
        into the run folder once it is claimed)."""
        given = auth.key_path(self.settings.evaluator.key_file)
        if given is not None:
            return auth.load_key(given)
        if resumed is not None and (resumed / auth.KEY_NAME).exists():
            return auth.load_key(resumed / auth.KEY_NAME)
        return auth.new_key()

    def log(self, level: str, text: str) -> None:
        if level == "warning":  # one call site per severity: rclpy refuses a second severity from one line
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def on_settings(self, settings) -> None:
        self.settings = self.settings.updated(**{n: v for n, v in settings.flat().items()
                                                 if n in NODE_SETTINGS["evolver"] and not SPECS[n].read_only})
        self.scheduler.settings = self.settings.transport

    # -- input --------------------------------------------------------------------------------------------------------
    def on_status(self, msg) -> None:
        if not auth.verify(msg, self.key):
            return self.health.reject("bad_mac", f"heartbeat claiming evaluator {msg.evaluator_id[:80]!r} "
                                                 f"(pid {msg.pid} on {msg.hostname[:80]!r})")
        try:
            topic = names.genotypes(msg.evaluator_id, msg.instance)
        except ValueError as exc:
            return self.health.reject("bad_heartbeat", str(exc))
        last = self.heartbeat_counters.get((msg.evaluator_id, msg.instance))
        if last is not None and msg.counter <= last:
            return self.health.reject("replayed", f"heartbeat {msg.counter} of {msg.evaluator_id[:80]!r} after "
                                                  f"{last}")
        self.heartbeat_counters[(msg.evaluator_id, msg.instance)] = msg.counter
        problem = self.scheduler.heartbeat(msg.evaluator_id, msg.hostname, msg.pid, int(msg.lease_id), msg.instance,
                                           int(msg.workers))
        if problem:
            return self.health.reject(*problem)
        known = self.pub_work.get(msg.evaluator_id)
        if known is None or known[0] != msg.instance:  # a new evaluator, or a restart: the new process's topic
            if known is not None:
                self.destroy_publisher(known[1])
            self.pub_work[msg.evaluator_id] = (msg.instance,
                                               self.create_publisher(msg_types.GenotypeBatch, topic, qos.WORK))

    def ready(self, evaluator_id: str) -> bool:
        """An evaluator gets leases once the work topic of its process has matched its subscription (a lease sent
        before would be lost: work topics are volatile)."""
        known = self.pub_work.get(evaluator_id)
        return known is not None and known[1].get_subscription_count() > 0

    def watch_evaluators(self) -> None:
        """A warning, in the log every ``no_evaluator_warning_s`` and as a standing WARN on /diagnostics, while
        work waits and no evaluator is there to do it."""
        now, limit = time.monotonic(), self.settings.transport.no_evaluator_warning_s
        if self.scheduler.evaluators or self.engine.done:
            self.last_evaluator_seen, self.health.warning = now, None
            return
        silent = now - self.last_evaluator_seen
        if silent >= limit:
            self.health.warning = f"no evaluator for {silent:.0f} s: work is waiting"
            if now - self.last_warning >= limit:
                self.last_warning = now
                self.get_logger().warning(
                    f"no evaluator has been seen for {silent:.0f} s; work is waiting. Start one with "
                    f"ROS_DOMAIN_ID={names.domain_id()} python -m amfea_ros.nodes.evaluator")

    def forget_departed(self) -> None:
        for evaluator_id in [e for e in self.pub_work if e not in self.scheduler.evaluators]:
            self.destroy_publisher(self.pub_work.pop(evaluator_id)[1])

    def on_fitness(self, msg) -> None:
        if not auth.verify(msg, self.key):
            return self.health.reject("bad_mac", f"result for lease {msg.lease_id} claiming evaluator "
                                                 f"{msg.evaluator_id[:80]!r}, run {msg.run_id[:80]!r}")
        t0 = time.perf_counter()
        records, problem = self.scheduler.accept(msg)  # selection and RMP update when a generation completes
        if problem:
            return self.health.reject(*problem)
        tell_time = time.perf_counter() - t0
        faults = sum(1 for e in msg.errors if e)
        if faults:
            self.health.count("faults", faults)
            self.get_logger().warning(f"lease {msg.lease_id} from {msg.evaluator_id}: {faults} individuals faulted "
                                      f"({next(e for e in msg.errors if e)[:200]}); they keep the fault fitness")
        for record in records:
            self.complete(record, tell_time)

    # -- generations --------------------------------------------------------------------------------------------------
    def step(self) -> None:
        if self.finished:
            return
        rival = self.claim.rival()
        if rival is not None and self.done_at is None:  # two owners after all (hosts that met late): the later stops
            self.get_logger().error(refusal(self, rival) + "; stopping this run where it stands")
            self.stop_reason = f"error: namespace owned by {rival.describe()}"
            self.finished, self.exit_code = True, 2
            return
        sched = self.scheduler
        if self.after is not None and sched.held_out_done:
            self.after.deliver(sched.held_out_results, time.perf_counter() - self.after_started)
            self.queue_due()
        if self.engine.done and self.after is None:
            return self.finish()
        now = time.monotonic()
        if now - self.last_step > STALL_S:  # this loop did not listen meanwhile: that is not the evaluators' silence
            sched.stalled(now - self.last_step)
        self.last_step = now
        sched.expire()
        self.rmp_image.poll()
        self.forget_departed()
        self.watch_evaluators()
        if sched.idle and self.after is None and not self.engine.done:
            t0 = time.perf_counter()
            sched.refill()  # builds the next offspring (operators)
            self.ask_time = time.perf_counter() - t0
            self.generation_started = time.perf_counter()
        for lease in sched.assign(self.ready):
            pub = self.pub_work[lease.evaluator_id][1]
            if lease.held_out is not None:
                pub.publish(auth.sign(messages.held_out_batch(msg_types, lease, self.run_id), self.key))
                continue
            seeds = training_seeds(self.settings, lease.generation) or ()
            pub.publish(auth.sign(messages.genotype_batch(msg_types, lease, self.engine, self.settings, self.run_id,
                                                          list(seeds)), self.key))

    def complete(self, record: dict, tell_time: float) -> None:
        c, evaluators = self.scheduler.counters, len(self.scheduler.evaluators)
        record.update(train_time=self.ask_time + tell_time,
                      eval_time=time.perf_counter() - self.generation_started - tell_time, evaluators=evaluators,
                      reassigned=c.reassigned, rejected=self.health.rejected,
                      evaluations_by_evaluator=dict(c.by_evaluator))
        self.evaluate_then_log(record)

    def evaluate_then_log(self, record: dict) -> None:
        """The evaluations due after the record's generation (AfterGeneration), queued for the evaluators before
        anything else; the record goes into the log when they are in."""
        self.after = AfterGeneration(self.engine, self.settings, record)
        self.queue_due()

    def queue_due(self) -> None:
        if self.after.done:
            record, self.after = self.after.record, None
            self.log_record(record)
            return
        self.scheduler.queue_held_out(self.after.jobs)
        self.after_started = time.perf_counter()

    def log_record(self, record: dict) -> None:
        evaluators = len(self.scheduler.evaluators)
        self.rundir.record(self.engine, record)
        g, c = record["generation"], self.scheduler.counters
        self.health.info.update(generation=g, evaluators=evaluators, accepted=c.accepted, reassigned=c.reassigned)
        self.publish_state(record)
        self.get_logger().info(f"{progress_line(record)}  {evaluators} evaluators")

    def publish_state(self, record: dict | None) -> None:
        engine = self.engine
        self.pub_rmp.publish(messages.rmp_array(engine.rmp))
        self.rmp_image.offer(engine.rmp, engine.generation)
        if record is not None:
            self.pub_stats.publish(messages.generation_stats(msg_types, record, self.get_clock().now().to_msg(),
                                                             self.run_id))
        for task in range(engine.num_tasks):
            best = engine.best(task)
            key = (best["individual_id"], best["fitness"])
            if self.best_published[task] != key:
                self.best_published[task] = key
                msg = auth.sign(messages.best_policy(msg_types, self.run_id, engine, task,
                                                     self.settings.space.activation, best), self.key)
                self.pub_best[task].publish(msg)
                self.pub_best_task[task].publish(msg)

    def work_in_hand(self) -> bool:
        """A stop before the run completed (its summary written) interrupts it (exit 130/143); after, while
        lingering, it is clean."""
        return self.done_at is None

    def close(self) -> None:
        """On a stop request or an error: checkpoint where the run stands, mid-generation included (results already
        in are kept; a resumed run leases only what is still pending), and a summary saying it is not complete."""
        if self.rundir is None or self.engine is None:
            return
        if self.rmp_image is not None:
            self.rmp_image.close()
        if self.after is not None:  # its held-out evaluation cut short: the record goes into the log without it
            self.rundir.record(self.engine, self.after.record)
            self.after = None
        summarised = self.summary_rejected
        if summarised is not None and dict(self.health.rejected) != summarised:
            # what it refused while it lingered (a forger's messages that came late) goes into the summary too
            try:
                self.rundir.update_summary(rejected=dict(self.health.rejected))
            except (OSError, ValueError) as exc:  # the summary as written at the end of the run stays
                self.get_logger().warning(f"summary.json not updated with the rejections since the run ended: {exc}")
        if self.done_at is None:  # stopped before the end (or during the final held-out evaluation)
            extra = {} if self.scheduler is None else {
                "rejected": self.health.rejected, "evaluations_by_evaluator": self.scheduler.counters.by_evaluator,
                "reassigned": self.scheduler.counters.reassigned}
            self.rundir.stop(self.engine, self.stop_reason or "interrupted", **extra)
            self.get_logger().info(f"stopped: checkpoint at generation {self.engine.generation} "
                                   f"({len(self.engine.ask())} individuals still pending); summary says complete: "
                                   f"false; continue with --resume --output-dir {self.rundir.path}")

    def finish(self) -> None:
        if self.done_at is None:
            self.done_at = time.monotonic()
            c = self.scheduler.counters
            self.rundir.write_summary(self.engine, rejected=self.health.rejected,
                                      evaluations_by_evaluator=c.by_evaluator, reassigned=c.reassigned)
            self.summary_rejected = dict(self.health.rejected)
            self.rmp_image.final(self.engine.rmp, self.engine.generation)
            if self.rmp_image.render is not None:  # without matplotlib nothing is drawn (said at start)
                self.get_logger().info(f"{names.RMP_IMAGE}: {self.rmp_image.drawn} drawn during the run (only "
                                       "while something subscribed), and the final one")
            self.get_logger().info(f"run complete after {self.engine.generation} generations; results in "
                                   f"{self.rundir.path}")
        if time.monotonic() - self.done_at >= self.settings.transport.linger_s:
            self.finished = True


def main(argv: list[str] | None = None) -> int:
    return run_node(EvolverNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
