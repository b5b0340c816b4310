"""Work scheduling between the evolver and its evaluators, without ROS: leases, heartbeats, reassignment and
exactly-once acceptance (what a lease and a reply must be: :mod:`.leases`).

The evolver leases the engine's pending individuals to evaluators, a host at a time: each evaluator (a host, one DDS
participant whatever its workers) gets its share of the generation's queue, of any tasks, as far as its workers can
take (``individuals_per_worker`` a worker, ``lease_size`` a message), in one lease, or several where it held nothing
(a small one first, :data:`FIRST_LEASE_EPISODES_PER_WORKER`, then the rest at once, or where several hosts start
together, in leases that double, a round across the hosts at a time); what it answers frees room for more. An
evaluator is alive while its heartbeats arrive; when it goes silent, restarts (same id, new pid) or a lease runs past
its timeout, the lease's individuals not answered yet go back to the queue. A reply answers some or
all of a lease's individuals, each exactly once, only from the evaluator holding the lease, for the generation it
was leased in, with clean numbers; everything else is rejected with a reason and changes nothing. Messages are read
by their fields only (any object with the fields of ``amfea_msgs``' FitnessBatch will do), so all of this is tested
without rclpy.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import zip_longest
from typing import NamedTuple

import numpy as np

from ..core import AMFEA, TellError
from ..envs.held_out import HeldOutJob, HeldOutResult
from ..settings import TransportSettings
from ..transport.convert import from_field
from .leases import Lease, Problem, check_reply
from .timing import Gaps


@dataclass
class Counters:
    accepted: int = 0
    by_evaluator: dict[str, int] = field(default_factory=dict)
    reassigned: int = 0


MAX_WORKERS = 4096
"""The most worker processes one evaluator may announce."""

FIRST_LEASE_EPISODES_PER_WORKER = 2
"""Episodes a worker in a host's first lease of a round, when it holds nothing (a generation's start), in whole
individuals (at least one): 2 individuals a worker at one episode each; one individual of Table II's 300 episodes
covers 150 workers, whose host cuts it into chunks. A small message is built, signed, sent and checked in a few
milliseconds, so the host's workers start on it while the rest of its share is on its way, instead of waiting for
the whole share's bytes to be hashed twice and sent."""

STALE = "stale_heartbeat"
"""What :meth:`Scheduler.heartbeat` returns for a heartbeat that waited too long to be read to count its evaluator
in: no fault of anyone's (the owner's start-up, a backlog), so its owner counts it rather than rejecting it."""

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
        episodes: episodes of one training evaluation (E).
        log: ``log(level, text)`` for joins, departures and reassignments (level ``info`` or ``warning``).
        clock: seconds, monotonic.
    """

    def __init__(self, engine: AMFEA, settings: TransportSettings, run_id: str, *, episodes: int = 1,
                 log: Callable[[str, str], None] = lambda level, text: None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.engine, self.settings, self.run_id, self.log, self.clock = engine, settings, run_id, log, clock
        self.episodes = episodes  # of a training evaluation: what a first lease is counted in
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
        self.heartbeat_gaps = Gaps()  # between two heartbeats of one evaluator, as they were read
        self.turn_gaps = Gaps()  # between two turns of the owner's loop
        self.read_lag: deque[float] = deque(maxlen=100_000)  # a heartbeat's seconds from its arrival to its reading
        self.read_lag_max = 0.0  # the largest of the run (the deque keeps the latest)

    # -- evaluators ---------------------------------------------------------------------------------------------------
    def heartbeat(self, evaluator_id: str, hostname: str, pid: int, lease_id: int = 0,
                  instance: str = "", workers: int = 1, received: float | None = None) -> Problem | None:
        """An evaluator is alive; ``lease_id`` is the oldest lease it is evaluating (0: idle), ``workers`` the
        individuals it runs at once (0, not announced, counts as 1). While it works on one of ours, none of its
        leases times out (those queued behind wait their turn). A heartbeat of the same id from another process
        (host, pid or instance token) is a restart.

        ``received`` (this scheduler's clock) is when the heartbeat reached this process, where it is read later:
        it was alive then. A heartbeat that waited in this process's queue (a burst of joins, a long turn of the
        owner's loop) is not its evaluator's silence; without it, a backlog longer than ``evaluator_timeout_s``
        takes every evaluator for gone, and their leases go out again into the same backlog."""
        if not evaluator_id or len(evaluator_id) > 256:
            return "bad_heartbeat", f"heartbeat with evaluator id {evaluator_id[:40]!r}"
        workers = workers or 1
        if not 1 <= workers <= MAX_WORKERS:
            return "bad_heartbeat", f"evaluator {evaluator_id[:40]!r} announces {workers} workers"
        now = self.clock()
        seen = now if received is None else min(now, received)
        self.waited(now - seen)
        if evaluator_id not in self.evaluators and now - seen > self.settings.evaluator_timeout_s:
            return STALE, (f"heartbeat of evaluator {evaluator_id[:40]!r} read {now - seen:.1f} s after it arrived: "
                           "too old to count it in (a fresher one will)")
        process = EvaluatorProcess(hostname, pid, instance)
        known = self.processes.get(evaluator_id)
        if evaluator_id not in self.evaluators:
            self.log("info", f"evaluator {evaluator_id} joined (pid {pid} on {hostname}, {workers} "
                             f"worker{'s' if workers > 1 else ''})")
        elif known is not None and known != process:
            # the same id from a new process: whatever the old one held is gone with it
            self.withdraw(evaluator_id, f"restarted (pid {known.pid} -> {pid})")
        self.heartbeat_gaps.event(evaluator_id, now)  # as read
        self.evaluators[evaluator_id] = max(seen, self.evaluators.get(evaluator_id, seen))
        self.processes[evaluator_id] = process
        self.workers[evaluator_id] = workers
        current = self.leases.get(lease_id)
        if current is not None and current.evaluator_id == evaluator_id:
            for lease in self.leases.values():
                if lease.evaluator_id == evaluator_id:
                    lease.active_at = max(lease.active_at, seen)
        return None

    def waited(self, seconds: float) -> None:
        """A heartbeat was read ``seconds`` after it arrived."""
        self.read_lag.append(seconds)
        self.read_lag_max = max(self.read_lag_max, seconds)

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
        self.turn_gaps.event("turn", now)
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
                self.heartbeat_gaps.forget(ev)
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
        self.queue(self.engine.ask())

    def queue(self, requests) -> None:
        """Queue the individuals of ``requests`` (``engine.ask()``'s, made elsewhere: on another thread) that are
        not queued or out already (``engine.ask_known()``'s, queued before the batch was bred)."""
        have = set(self.unleased).union(*(le.individual_ids for le in self.leases.values() if le.held_out is None))
        self.unleased.extend(r.individual_id for r in requests if r.individual_id not in have)

    def capacity(self, evaluator_id: str) -> int:
        """Individuals an evaluator may hold at once: ``individuals_per_worker`` for each worker it announced."""
        return self.settings.individuals_per_worker * self.workers.get(evaluator_id, 1)

    def in_hand(self) -> Counter:
        """Individuals (and held-out policies) each evaluator holds, not answered yet."""
        held: Counter = Counter()
        for lease in self.leases.values():
            held[lease.evaluator_id] += lease.outstanding
        return held

    def assign(self, ready: Callable[[str], bool] = lambda evaluator_id: True) -> list[Lease]:
        """New leases for the evaluators that are ``ready`` (their work topic matched), least loaded first: the
        held-out evaluations first, one policy a lease; then to each its share of the queue, in proportion to its
        workers among the ready ones, as far as its :meth:`capacity` allows, in one lease (several of ``lease_size``
        where its share is larger). An evaluator gets more once it has room for a worker's worth of its share
        (partial replies free it), so a generation goes out in a few leases a host, not a lease an answer.

        A host that holds nothing gets a small lease first (:data:`FIRST_LEASE_EPISODES_PER_WORKER`). Where several
        such hosts wait, the rest of each share follows in leases that double in size, sent a round across the
        hosts at a time: every host starts within a round of small messages, and each next round's bytes go out
        while the hosts work on the rounds before (each twice the last), instead of the last host waiting for every
        other host's whole share to be built, signed and sent."""
        if not self.held_out_queue and not self.unleased:
            return []
        hosts = [e for e in self.evaluators if ready(e)]
        held = self.in_hand()
        room = {e: self.capacity(e) - held[e] for e in hosts}
        out: list[Lease] = []
        while self.held_out_queue and any(r > 0 for r in room.values()):
            ev = min((e for e in hosts if room[e] > 0), key=lambda e: 1 - room[e] / self.capacity(e))
            out.append(self._held_out_lease(ev))
            room[ev] -= 1
            held[ev] += 1  # it holds work now: no small first lease for it below
        if self.held_out_queue or not self.unleased or not hosts:
            return out
        queued, workers = len(self.unleased), sum(self.workers.get(e, 1) for e in hosts)
        left, plans = queued, []
        for ev in sorted(hosts, key=lambda e: 1 - room[e] / self.capacity(e)):
            fair = -(-queued * self.workers.get(ev, 1) // workers)  # its share of the queue
            share = min(room[ev], fair, left)
            if share < 1 or share < min(fair, self.workers.get(ev, 1), left):
                continue  # room for less than a worker's worth of its share: more answers first
            plans.append((ev, share, held[ev] == 0))  # holding nothing, its workers wait: a small lease first
            left -= share
        starting = sum(first for _, _, first in plans)
        rounds = [self._sizes(share, self.workers.get(ev, 1), first, starting > 1) for ev, share, first in plans]
        for sizes in zip_longest(*rounds):  # a round across the hosts at a time
            for (ev, _, _), size in zip(plans, sizes):
                if size:
                    out.append(self._lease(ev, size))
        return out

    def _sizes(self, share: int, workers: int, first: bool, doubling: bool) -> list[int]:
        """The leases of a host's ``share``: a small first one where it holds nothing, then (``doubling``, other
        hosts waiting too) each twice the last, else the rest at once; none over ``lease_size``."""
        cap, sizes = self.settings.lease_size, []
        size = max(1, -(-FIRST_LEASE_EPISODES_PER_WORKER * workers // max(1, self.episodes))) if first else share
        while share > 0:
            sizes.append(min(share, size, cap))
            share -= sizes[-1]
            size = 2 * sizes[-1] if doubling else share
        return sizes

    def _held_out_lease(self, evaluator_id: str) -> Lease:
        job = self.held_out_queue.popleft()
        lease = Lease(self.next_lease, evaluator_id, [job.key], self.clock(), self.engine.generation,
                      held_out=job)  # of the generation just completed
        self.leases[lease.lease_id] = lease
        self.next_lease += 1
        return lease

    def _lease(self, evaluator_id: str, size: int) -> Lease:
        """The next ``size`` queued individuals, grouped by task (the message's groups; queue order within each)."""
        engine = self.engine
        ids = [self.unleased.popleft() for _ in range(min(size, len(self.unleased)))]
        tasks = {i: engine.skill_factor(i) for i in ids}
        ids.sort(key=tasks.__getitem__)  # stable: each task's individuals keep their order
        lease = Lease(self.next_lease, evaluator_id, ids, self.clock(), engine.next_generation)
        self.leases[lease.lease_id] = lease
        self.next_lease += 1
        return lease

    def accept(self, msg) -> tuple[list[dict], Problem | None]:
        """Take a FitnessBatch (all or some of a lease's individuals): the engine records it completed (zero or
        one) or why it was rejected."""
        problem = check_reply(msg, self.run_id, self.leases, self.evaluators, self.finished_leases)
        if problem:
            return [], problem
        lease = self.leases[msg.lease_id]
        if lease.held_out is not None:
            job = lease.held_out
            self.held_out_results[job.key] = HeldOutResult(float(msg.success[0]), float(msg.fitness[0]), job.episodes,
                                                           int(msg.steps[0]), float(msg.seconds))
            self._done(lease)
            return [], None
        ids = from_field(msg.individual_ids, np.uint64).astype(np.int64)
        try:
            records = self.engine.tell(ids, from_field(msg.fitness, np.float64), from_field(msg.success, np.float32),
                                       from_field(msg.steps, np.uint32))
        except TellError as exc:
            return [], ("invalid", f"lease {msg.lease_id} rejected: {exc}")
        lease.told.update(ids.tolist())
        lease.active_at = self.clock()
        if not lease.outstanding:
            self._done(lease)
        c = self.counters
        c.accepted += ids.size
        c.by_evaluator[msg.evaluator_id] = c.by_evaluator.get(msg.evaluator_id, 0) + ids.size
        return records, None

    def completes(self, msg) -> bool:
        """Whether taking this reply would complete the generation in progress (it answers every individual of it
        not answered yet); read from its ids only, unchecked."""
        untold = len(self.unleased) + sum(le.outstanding for le in self.leases.values() if le.held_out is None)
        lease = self.leases.get(msg.lease_id)
        return lease is not None and lease.held_out is None and len(set(msg.individual_ids)) == untold

    def _done(self, lease: Lease) -> None:
        del self.leases[lease.lease_id]
        self.finished_leases.append(lease.lease_id)
