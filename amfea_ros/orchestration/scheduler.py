"""Work scheduling between the evolver and its evaluators, without ROS: leases, heartbeats, reassignment,
exactly-once acceptance, and the validators of both sides.

The evolver leases the engine's pending individuals to evaluators in small batches of one task (a lease). An
evaluator is alive while its heartbeats arrive; when it goes silent, restarts (same id, new pid) or a lease runs past
its timeout, the lease's individuals go back to the queue. A reply is accepted exactly once, only from the evaluator
holding the lease, for the generation it was leased in, with clean numbers; everything else is rejected with a reason
and changes nothing. Messages are read by their fields only (any object with the fields of ``amfea_msgs``'
GenotypeBatch / FitnessBatch will do), so all of this is tested without rclpy.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..core import AMFEA, TellError
from ..envs.held_out import SUITES, HeldOutJob, HeldOutResult
from ..settings import BONUS_FORMS, FITNESSES, GOAL_MODES, RANDOMIZED_GOALS, SPECS, TransportSettings
from ..transport.convert import from_field
from .policyfile import policy_problem

Problem = tuple[str, str]
"""``(reason, explanation)`` of a rejected input; the reason is a counter name on /diagnostics."""


@dataclass
class Lease:
    lease_id: int
    evaluator_id: str
    individual_ids: list[int]
    sent_at: float
    generation: int = 0
    task: int = 0
    held_out: HeldOutJob | None = None
    """A held-out evaluation of one task's best policy (``individual_ids`` is then ``[job.key]``)."""
    active_at: float = 0.0
    """The last time this lease's evaluator said it was working on one of our leases (or ``sent_at``): the lease
    timeout runs from here, so it follows the work however long an evaluation takes."""


@dataclass
class Counters:
    accepted: int = 0
    by_evaluator: dict[str, int] = field(default_factory=dict)
    reassigned: int = 0


def check_reply(msg, run_id: str, leases: dict[int, Lease], evaluators, finished) -> Problem | None:
    """Why a FitnessBatch cannot be taken, or None. Never raises; a rejected reply changes nothing (its lease stays
    out until answered properly, timed out or its evaluator vanishes)."""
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
    if not np.all(np.isfinite(from_field(msg.fitness, np.float64))):
        return "non_finite", f"lease {msg.lease_id}: NaN/Inf fitness"
    success = from_field(msg.success, np.float32)
    if not np.all((success >= 0) & (success <= 1)):
        return "bad_success", f"lease {msg.lease_id}: success outside [0, 1]: {success.tolist()[:10]}"
    return None


def validate_lease(msg, max_parameters: int) -> Problem | None:
    """Why a GenotypeBatch cannot be evaluated, or None. Never raises."""
    episodes, steps = SPECS["episodes"], SPECS["steps"]
    if len(msg.parameters) > max_parameters:
        return "oversized", f"{len(msg.parameters)} parameters (limit {max_parameters})"
    problem = policy_problem(msg.task, from_field(msg.architecture, np.uint32), from_field(msg.parameters, np.float32),
                             msg.activation, len(msg.individual_ids))
    if problem is not None:  # an unknown activation is a setting of the lease
        return ("bad_settings" if problem[0] == "bad_activation" else problem[0]), problem[1]
    if msg.held_out_protocol:
        if len(msg.individual_ids) != 1:  # held-out work: one policy, its job's key as its id
            return "bad_settings", f"a held-out lease of {len(msg.individual_ids)} policies (one per lease)"
        if msg.held_out_protocol not in (*SUITES, "custom") or not 1 <= msg.episodes <= episodes.high \
                or msg.seed < 1:
            return "bad_settings", (f"held-out protocol {msg.held_out_protocol[:20]!r}, episodes {msg.episodes}, "
                                    f"seed {msg.seed}")
        return None
    if (not (episodes.low <= msg.episodes <= episodes.high and steps.low <= msg.steps <= steps.high)
            or msg.goals not in GOAL_MODES):
        return "bad_settings", f"episodes {msg.episodes}, steps {msg.steps}, goals {msg.goals[:20]!r}"
    if msg.goals in RANDOMIZED_GOALS and len(msg.episode_seeds) != msg.episodes:
        return "bad_settings", f"{len(msg.episode_seeds)} episode seeds for {msg.episodes} episodes"
    if not (math.isfinite(msg.early_success_bonus) and msg.early_success_bonus >= 0):
        return "bad_settings", f"early-success bonus {msg.early_success_bonus} (must be finite and >= 0)"
    if msg.early_success_bonus_form not in BONUS_FORMS:
        return "bad_settings", f"early-success bonus form {msg.early_success_bonus_form[:20]!r}"
    if msg.fitness not in FITNESSES or (msg.fitness == "progress" and msg.early_success_bonus > 0):
        return "bad_settings", f"fitness {msg.fitness[:20]!r} with early-success bonus {msg.early_success_bonus}"
    return None


MAX_WORKERS = 4096
"""The most worker processes one evaluator may announce."""

STALL_S = 1.0
"""A gap between two turns of the owner's loop longer than this is a stall of its own (:meth:`Scheduler.turn`)."""


class EvaluatorProcess(NamedTuple):
    """Where an evaluator's heartbeats come from; another one under the same id is a restart."""

    hostname: str
    pid: int
    instance: str = ""


class Scheduler:
    """The evolver's side: which individuals are out with whom, and what comes back.

    Args:
        engine: the ask/tell engine whose pending individuals are leased.
        settings: lease sizes and timeouts (read on every call, so a new value applies at once).
        run_id: the id replies must carry.
        log: ``log(level, text)`` for joins, departures and reassignments (level ``info`` or ``warning``).
        clock: seconds, monotonic.
    """

    def __init__(self, engine: AMFEA, settings: TransportSettings, run_id: str, *,
                 log: Callable[[str, str], None] = lambda level, text: None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.engine, self.settings, self.run_id, self.log, self.clock = engine, settings, run_id, log, clock
        self.evaluators: dict[str, float] = {}  # id -> last heartbeat
        self.processes: dict[str, EvaluatorProcess] = {}  # id -> the process its heartbeats come from
        self.workers: dict[str, int] = {}  # id -> the worker processes it announces (its leases scale with them)
        self.leases: dict[int, Lease] = {}
        self.unleased: deque[int] = deque()
        self.finished_leases: deque[int] = deque(maxlen=10_000)  # replies to these again are duplicates
        self.next_lease = 1
        self.counters = Counters()
        self.held_out_queue: deque[HeldOutJob] = deque()
        self.held_out_results: dict[int, HeldOutResult] = {}
        self.last_turn = clock()  # the owner's loop's last turn (:meth:`turn`)

    # -- evaluators ---------------------------------------------------------------------------------------------------
    def heartbeat(self, evaluator_id: str, hostname: str, pid: int, lease_id: int = 0,
                  instance: str = "", workers: int = 1) -> Problem | None:
        """An evaluator is alive; ``lease_id`` is the oldest lease it is evaluating (0: idle), ``workers`` the
        individuals it runs at once (0, not announced, counts as 1). While it works on one of ours, none of its
        leases times out (those queued behind wait their turn). A heartbeat of the same id from another process
        (host, pid or instance token) is a restart."""
        if not evaluator_id or len(evaluator_id) > 256:
            return "bad_heartbeat", f"heartbeat with evaluator id {evaluator_id[:40]!r}"
        workers = workers or 1
        if not 1 <= workers <= MAX_WORKERS:
            return "bad_heartbeat", f"evaluator {evaluator_id[:40]!r} announces {workers} workers"
        process = EvaluatorProcess(hostname, pid, instance)
        known = self.processes.get(evaluator_id)
        if evaluator_id not in self.evaluators:
            self.log("info", f"evaluator {evaluator_id} joined (pid {pid} on {hostname}, {workers} "
                             f"worker{'s' if workers > 1 else ''})")
        elif known is not None and known != process:
            # the same id from a new process: whatever the old one held is gone with it
            self.withdraw(evaluator_id, f"restarted (pid {known.pid} -> {pid})")
        now = self.clock()
        self.evaluators[evaluator_id] = now
        self.processes[evaluator_id] = process
        self.workers[evaluator_id] = workers
        current = self.leases.get(lease_id)
        if current is not None and current.evaluator_id == evaluator_id:
            for lease in self.leases.values():
                if lease.evaluator_id == evaluator_id:
                    lease.active_at = now
        return None

    def withdraw(self, evaluator_id: str, why: str) -> None:
        """Put every lease of ``evaluator_id`` back in the queue."""
        for lease in [le for le in self.leases.values() if le.evaluator_id == evaluator_id]:
            self._requeue(lease, f"of {evaluator_id} withdrawn: evaluator {why}")

    def _requeue(self, lease: Lease, why: str) -> None:
        del self.leases[lease.lease_id]
        if lease.held_out is not None:
            self.held_out_queue.appendleft(lease.held_out)
            self.log("warning", f"held-out lease {lease.lease_id} {why}: back in the queue")
            return
        back = [i for i in lease.individual_ids if self.engine.pending(i)]
        self.unleased.extendleft(reversed(back))
        self.counters.reassigned += len(back)
        self.log("warning", f"lease {lease.lease_id} {why}: {len(back)} individuals back in the queue")

    def stalled(self, seconds: float) -> None:
        """This process was not listening for ``seconds`` (a long breeding step, a starved CPU): the heartbeats of
        that time may still wait unread, so silence is counted from where it was when the stall began. Without
        this, every evaluator would look gone after any stall longer than ``evaluator_timeout_s``."""
        now = self.clock()
        for ev, seen in self.evaluators.items():
            self.evaluators[ev] = min(now, seen + seconds)
        for lease in self.leases.values():
            lease.active_at = min(now, max(lease.sent_at, lease.active_at) + seconds)

    def turn(self) -> None:
        """A turn of the owner's loop: a gap since the last turn (or since this scheduler was made) longer than
        ``STALL_S`` is the owner's own stall (:meth:`stalled`), not its evaluators' silence; then :meth:`expire`."""
        now = self.clock()
        if now - self.last_turn > STALL_S:
            self.stalled(now - self.last_turn)
        self.last_turn = now
        self.expire()

    def expire(self) -> None:
        """Take work back from evaluators that went silent and from leases that ran past their timeout."""
        now, s = self.clock(), self.settings
        for ev, seen in list(self.evaluators.items()):
            if now - seen > s.evaluator_timeout_s:
                del self.evaluators[ev]
                self.log("warning", f"evaluator {ev} vanished (no heartbeat for {now - seen:.1f} s)")
        for lease in list(self.leases.values()):
            if lease.evaluator_id not in self.evaluators:
                self._requeue(lease, f"of {lease.evaluator_id} lost: the evaluator vanished")
            elif now - max(lease.sent_at, lease.active_at) > s.lease_timeout_s:
                self._requeue(lease, f"of {lease.evaluator_id} timed out: no work on it for {s.lease_timeout_s} s")

    # -- work ---------------------------------------------------------------------------------------------------------
    @property
    def idle(self) -> bool:
        """Nothing queued and nothing out: the next generation's offspring may be asked for."""
        return not self.unleased and not self.leases and not self.held_out_queue

    def queue_held_out(self, jobs: list[HeldOutJob]) -> None:
        """Held-out evaluations to lease before any further training work (one policy per lease)."""
        self.held_out_results = {}
        self.held_out_queue.extend(jobs)

    @property
    def held_out_done(self) -> bool:
        return not self.held_out_queue and not any(le.held_out is not None for le in self.leases.values())

    def refill(self) -> None:
        """Queue the engine's pending individuals (builds the next offspring)."""
        self.unleased.extend(r.individual_id for r in self.engine.ask())

    def slots(self, evaluator_id: str) -> int:
        """Leases an evaluator may hold at once: ``leases_per_evaluator`` per worker it announced."""
        return self.settings.leases_per_evaluator * self.workers.get(evaluator_id, 1)

    def assign(self, ready: Callable[[str], bool] = lambda evaluator_id: True) -> list[Lease]:
        """New leases for the least busy evaluators that are ``ready`` (their work topic matched), up to
        :meth:`slots` each."""
        out: list[Lease] = []
        busy: dict[str, int] = {}
        for lease in self.leases.values():
            busy[lease.evaluator_id] = busy.get(lease.evaluator_id, 0) + 1
        room = [e for e in self.evaluators if ready(e) and busy.get(e, 0) < self.slots(e)]
        while room and (self.held_out_queue or self.unleased):  # one lease at a time to the least loaded
            ev = min(room, key=lambda e: busy.get(e, 0) / self.slots(e))
            out.append(self._held_out_lease(ev) if self.held_out_queue else self._lease(ev))
            busy[ev] = busy.get(ev, 0) + 1
            if busy[ev] >= self.slots(ev):
                room.remove(ev)
        return out

    def _held_out_lease(self, evaluator_id: str) -> Lease:
        job = self.held_out_queue.popleft()
        engine = self.engine
        lease = Lease(self.next_lease, evaluator_id, [job.key], self.clock(), engine.generation, job.index,
                      held_out=job)  # of the generation just completed
        self.leases[lease.lease_id] = lease
        self.next_lease += 1
        return lease

    def _lease(self, evaluator_id: str) -> Lease:
        engine, s = self.engine, self.settings
        task = engine.skill_factor(self.unleased[0])
        # One task per lease: take queued individuals of that task, keeping the others' order. Leases shrink as the
        # queue drains, so a generation's tail is spread over every evaluator instead of leaving one to finish a
        # full lease while the others idle.
        slots = max(1, sum(self.slots(e) for e in self.evaluators))
        size = max(1, min(s.lease_size, -(-len(self.unleased) // slots)))
        ids, rest = [], deque()
        while self.unleased and len(ids) < size:
            i = self.unleased.popleft()
            (ids if engine.skill_factor(i) == task else rest).append(i)
        self.unleased.extendleft(reversed(rest))
        lease = Lease(self.next_lease, evaluator_id, ids, self.clock(), engine.next_generation, task)
        self.leases[lease.lease_id] = lease
        self.next_lease += 1
        return lease

    def accept(self, msg) -> tuple[list[dict], Problem | None]:
        """Take a FitnessBatch: the engine records it completed (zero or one) or why it was rejected."""
        problem = check_reply(msg, self.run_id, self.leases, self.evaluators, self.finished_leases)
        if problem:
            return [], problem
        lease = self.leases[msg.lease_id]
        if lease.held_out is not None:
            job = lease.held_out
            self.held_out_results[job.key] = HeldOutResult(float(msg.success[0]), float(msg.fitness[0]), job.episodes,
                                                           int(msg.steps[0]), float(msg.seconds))
            del self.leases[msg.lease_id]
            self.finished_leases.append(msg.lease_id)
            return [], None
        ids = from_field(msg.individual_ids, np.uint64).astype(np.int64)
        try:
            records = self.engine.tell(ids, from_field(msg.fitness, np.float64), from_field(msg.success, np.float32),
                                       from_field(msg.steps, np.uint32))
        except TellError as exc:
            return [], ("invalid", f"lease {msg.lease_id} rejected: {exc}")
        del self.leases[msg.lease_id]
        self.finished_leases.append(msg.lease_id)
        c = self.counters
        c.accepted += ids.size
        c.by_evaluator[msg.evaluator_id] = c.by_evaluator.get(msg.evaluator_id, 0) + ids.size
        return records, None
