"""The evolver node: pumps the engine's ask/tell through the scheduler's leases, and publishes the run's state.

    python -m amfea_ros.nodes.evolver --ros-args --params-file amfea_ros/config/amfea.yaml -p generations:=20

Parameters: the run, space, algorithm, evaluation and transport settings of :mod:`amfea_ros.settings` (read-only
but the transport ones, which apply at once when set). Topics and QoS: docs/ros_api.md.
"""

from __future__ import annotations

import time

from ..envs.engines import new_engine
from ..orchestration.jobs import RecordQueue
from ..orchestration.rundir import READY
from ..orchestration.scheduler import Scheduler
from ..orchestration.timing import GenerationClock
from ..runlog import progress_line
from ..settings import NODE_SETTINGS, SPECS
from ..transport import messages, names, qos
from .claims import claim_run, given_parameters, refusal
from .common import Health, SuiteNode, declare_settings, run_node
from .evaluator_links import EvaluatorLinks
from .run_state import RunStatePublisher

msg_types, _ = messages.import_messages()


class EvolverNode(SuiteNode):
    def __init__(self) -> None:
        super().__init__("evolver")
        self.settings = declare_settings(self, "evolver", on_change=self.on_settings)
        # what close() reads, set before anything that can fail: a start that stops half-way closes cleanly
        self.rundir = self.engine = self.scheduler = self.state = None
        self.records: RecordQueue | None = None  # complete generations on their way into the run log
        self.summary_rejected: dict | None = None  # the rejections the final summary holds, once written
        self.done_at: float | None = None  # when the run ended (it lingers linger_s after)

    def configure(self) -> None:
        """The namespace and the run folder claimed (spinning while the claim settles), then the run opened."""
        run = claim_run(self, self.settings, given_parameters(self, "evolver"))  # before anything is written
        self.namespace_lock, self.claim, self.key, self.settings, self.rundir = (
            run.namespace_lock, run.claim, run.key, run.settings, run.rundir)
        self.engine = self.rundir.open(run_id=self.claim.own.run_id) or new_engine(self.settings)
        self.run_id = self.claim.own.wire_run_id
        self.health = Health(self, "evolver")
        self.scheduler = Scheduler(self.engine, self.settings.transport, self.run_id, log=self.log_line)
        self.clock = GenerationClock()  # the run's loop starts here
        self.links = EvaluatorLinks(self, self.scheduler, self.health, self.key, self.clock.transport)
        self.records = RecordQueue(self.engine, self.settings, self.scheduler, self.clock)
        self.state = RunStatePublisher(self, self.engine, self.run_id, self.key, self.settings.space.activation,
                                       self.settings.transport.rmp_image_period_s)
        self.create_subscription(msg_types.FitnessBatch, names.FITNESS, self.on_fitness, qos.WORK)
        if self.engine.population is not None:  # resumed: publish the state we continue from
            self.state.publish(None)
        redo = self.rundir.final_record_to_redo(self.engine)
        if redo is not None:  # a stop cut the final evaluation short: the evaluators do it now
            self.records.add(redo)
        self.get_logger().info(started(self.settings, self.engine, self.rundir))
        self.get_logger().info(READY)  # launch_scripts/bringup.py starts the evaluators on this line

    def on_settings(self, settings) -> None:
        self.settings = self.settings.updated(**{n: v for n, v in settings.flat().items()
                                                 if n in NODE_SETTINGS["evolver"] and not SPECS[n].read_only})
        self.scheduler.settings = self.settings.transport

    # -- input --------------------------------------------------------------------------------------------------------
    def on_fitness(self, msg) -> None:
        if not self.links.verified(msg):
            return self.health.reject("bad_mac", f"result for lease {msg.lease_id} claiming evaluator "
                                                 f"{msg.evaluator_id[:80]!r}, run {msg.run_id[:80]!r}")
        with self.clock.tell:
            records, problem = self.scheduler.accept(msg)  # selection and RMP update when a generation completes
        if problem:
            return self.health.reject(*problem)
        self.health.faulted(msg.errors, f"lease {msg.lease_id} from {msg.evaluator_id}")
        for record in records:
            self.complete(record)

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
        self.records.poll()
        if self.engine.done and not self.records.evaluating:
            self.write_record()
            return self.finish()
        sched.turn()  # a stall of this loop is not the evaluators' silence
        self.state.rmp_image.poll()
        self.links.upkeep(self.settings.transport.no_evaluator_warning_s, not self.engine.done)
        if sched.idle and not self.records.evaluating and not self.engine.done:
            with self.clock.asking():
                sched.refill()  # builds the next offspring (operators)
        for lease in sched.assign(self.links.ready):
            self.links.send(lease, self.engine, self.settings, self.run_id)
            self.clock.work_out()
        self.write_record()  # the previous generation's, if complete: while the hosts work on this one

    def counts(self) -> dict:
        """What the record of a generation and the summary say of the run's traffic."""
        c = self.scheduler.counters
        return {"rejected": self.health.rejected, "evaluations_by_evaluator": dict(c.by_evaluator),
                "reassigned": c.reassigned}

    def complete(self, record: dict) -> None:
        """A generation is complete: the evaluations due after it, then its record (:class:`RecordQueue`)."""
        record.update(self.clock.completed(), evaluators=len(self.scheduler.evaluators), **self.counts())
        self.records.add(record)

    def write_record(self) -> None:
        """The complete record, if there is one: into the run folder, on the topics and the log."""
        record = self.records.take()
        if record is None:
            return
        evaluators = len(self.scheduler.evaluators)
        self.rundir.record(self.engine, record)
        g, c = record["generation"], self.scheduler.counters
        self.health.info.update(generation=g, evaluators=evaluators, accepted=c.accepted, reassigned=c.reassigned)
        self.state.publish(record)
        self.get_logger().info(f"{progress_line(record)}  {evaluators} evaluators")

    def work_in_hand(self) -> bool:
        """A stop before the run completed (its summary written) interrupts it (exit 130/143); after, while
        lingering, it is clean."""
        return self.done_at is None

    def close(self) -> None:
        """On a stop request or an error: checkpoint where the run stands, mid-generation included (results already
        in are kept; a resumed run leases only what is still pending), and a summary saying it is not complete."""
        if self.rundir is None or self.engine is None:
            return
        if self.records is not None:
            self.get_logger().info(self.links.liveness_line())
            self.write_record()  # complete, not written yet
            cut = self.records.cut_short()
            if cut is not None:  # its held-out evaluation cut short: the record goes into the log without it
                self.rundir.record(self.engine, cut)
        if self.state is not None:
            self.state.close()
        if self.summary_rejected not in (None, dict(self.health.rejected)):
            # what it refused while it lingered (a forger's messages that came late) goes into the summary too
            problem = self.rundir.update_summary(rejected=dict(self.health.rejected))
            if problem:  # the summary as written at the end of the run stays
                self.get_logger().warning(f"summary.json not updated with the rejections since the run ended: "
                                          f"{problem}")
        if self.done_at is None:  # stopped before the end (or during the final held-out evaluation)
            extra = {} if self.scheduler is None else self.counts()
            self.rundir.stop(self.engine, self.stop_reason or "interrupted", **extra)
            self.get_logger().info(f"stopped: checkpoint at generation {self.engine.generation} "
                                   f"({len(self.engine.ask())} individuals still pending); summary says complete: "
                                   f"false; continue with --resume --output-dir {self.rundir.path}")

    def finish(self) -> None:
        if self.done_at is None:
            self.done_at = time.monotonic()
            self.rundir.write_summary(self.engine, **self.counts())
            self.summary_rejected = dict(self.health.rejected)
            self.state.final()
            self.get_logger().info(f"run complete after {self.engine.generation} generations; results in "
                                   f"{self.rundir.path}")
        if time.monotonic() - self.done_at >= self.settings.transport.linger_s:
            self.finished = True


def started(settings, engine, rundir) -> str:
    """The evolver's first line of the run."""
    a = settings.algorithm
    return (f"{engine.num_tasks} tasks, P_k={a.pop_per_task}, {a.generations} generations, genotype "
            f"{engine.space.dim} genes; run {rundir.run_id} (start {rundir.start}); output in {rundir.path}"
            + (f"; resumed at generation {engine.generation}" if rundir.start > 1 else ""))


def main(argv: list[str] | None = None) -> int:
    return run_node(EvolverNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
