"""The evolver node: pumps the engine's ask/tell through the scheduler's leases, and publishes the run's state.

    python -m amfea_ros.nodes.evolver --ros-args --params-file amfea_ros/config/amfea.yaml -p generations:=20

Parameters: the run, space, algorithm, evaluation and transport settings of :mod:`amfea_ros.settings` (read-only
but the transport ones, which apply at once when set). Topics and QoS: docs/ros_api.md.
"""

from __future__ import annotations

import time
from functools import partial

from ..envs.engines import new_engine
from ..orchestration.background import Background
from ..orchestration.flow import GenerationFlow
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
        self.rundir = self.engine = self.scheduler = self.state = self.records = self.flow = None
        self.summary_rejected: dict | None = None  # the rejections the final summary holds, once written
        self.done_at: float | None = None  # when the run ended (it lingers linger_s after)

    def configure(self) -> None:
        """The namespace and the run folder claimed (spinning while the claim settles), then the run opened."""
        run = claim_run(self, self.settings, given_parameters(self, "evolver"))  # before anything is written
        self.namespace_lock, self.claim, self.key, self.settings, self.rundir = (
            run.namespace_lock, run.claim, run.key, run.settings, run.rundir)
        self.engine = self.rundir.open(run_id=self.claim.own.run_id) or new_engine(self.settings)
        self.run_id, self.health = self.claim.own.wire_run_id, Health(self, "evolver")
        self.scheduler = Scheduler(self.engine, self.settings.transport, self.run_id, log=self.log_line,
                                   episodes=self.settings.evaluation.episodes)
        self.clock = GenerationClock()  # the run's loop starts here
        self.links = EvaluatorLinks(self, self.scheduler, self.health, self.key, self.clock.transport)
        self.records = RecordQueue(self.engine, self.settings, self.scheduler, self.clock)  # complete generations
        # breeding and the records' files on a thread of their own, which wakes this loop as each is done
        self.flow = GenerationFlow(self.engine, self.scheduler, self.records, self.rundir, self.clock,
                                   Background(self.create_guard_condition(lambda: None).trigger))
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
        self.take(msg)

    def take(self, msg) -> None:
        taken = self.flow.accept(msg)
        if taken is None:  # it waits while a record is stored
            return
        records, problem = taken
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
        self.records.poll()
        if self.engine.done and not self.records.evaluating and self.flow.settled:
            return self.finish()
        self.links.turn()  # neither a stall of this loop nor a backlog in its reader is the evaluators' silence
        self.state.rmp_image.poll()
        self.links.upkeep(self.settings.transport.no_evaluator_warning_s, not self.engine.done)
        build = partial(self.links.build, engine=self.engine, settings=self.settings, run_id=self.run_id)
        for record in self.flow.step(self.links.ready, build, self.links.publish):
            self.announce(record)
        for msg in self.flow.undeferred():
            self.take(msg)

    @property
    def busy(self) -> bool:
        """Leases given out and not sent yet: the loop reads what is ready and sends on."""
        return self.flow is not None and bool(self.flow.outbox)

    def counts(self) -> dict:
        """What the record of a generation and the summary say of the run's traffic."""
        c = self.scheduler.counters
        return {"rejected": self.health.rejected, "evaluations_by_evaluator": dict(c.by_evaluator),
                "reassigned": c.reassigned}

    def complete(self, record: dict) -> None:
        """A generation is complete: the evaluations due after it, then its record (:class:`RecordQueue`)."""
        record.update(self.clock.completed(), evaluators=len(self.scheduler.evaluators), **self.counts())
        self.records.add(record)

    def announce(self, record: dict) -> None:
        """A record stored in the run folder: on the topics and in the log."""
        evaluators = len(self.scheduler.evaluators)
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
            for record in self.flow.close():  # no checkpoint of an engine half-way through breeding
                self.announce(record)
            self.get_logger().info(self.links.liveness_line())
            ready = self.records.take()  # complete, not given to the thread yet
            if ready is not None:
                self.rundir.record(self.engine, ready)
                self.announce(ready)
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
