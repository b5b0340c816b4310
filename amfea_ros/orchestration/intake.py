"""The evaluator's side of a lease, without ROS: which leases it takes, the jobs they become, the replies they give.

:class:`LeaseIntake` refuses what must not be evaluated (replays, leases for another evaluator, malformed ones,
duplicates, a full queue), parks a lease of another run than the one it follows for a claim lease (taken up if the
evaluator comes to follow that run), queues the rest, hands out its individuals (or held-out policies) as jobs
of whole individuals or, when fewer episodes are left than the workers need, of chunks of their episodes, and
assembles the results in the lease's order, whoever ran them and in whatever order they came back. A job given back
(its worker died) runs again; each episode's result is taken exactly once. Messages are read
by their fields only, as in :mod:`.scheduler`, so all of this is tested without rclpy.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..envs import EvalJob, EvalResult, EvalSettings, HeldOutJob
from ..envs.rollout import assemble
from ..envs.workers import WorkerJob, job_steps
from ..policy.mlp import param_count
from ..transport.convert import from_field
from .leases import Problem, lease_groups, validate_lease
from .ownership import run_of


def lease_jobs(msg, fast: bool) -> list[WorkerJob]:
    """Per individual of a (validated) lease, in its order, the job of all its episodes (or its held-out policy),
    ticketed ``(run_id, lease_id, row, first episode, episodes)``."""
    params = from_field(msg.parameters, np.float32)
    ids = [int(i) for i in msg.individual_ids]
    seeds = tuple(int(s) for s in msg.episode_seeds) or None
    settings = None if msg.held_out_protocol else EvalSettings.from_message(msg)
    jobs = []
    for group in lease_groups(msg):
        arch, count = group.architecture, param_count(group.architecture)
        for k in range(group.size):
            row = group.first + k
            row_params = params[group.offset + k * count:group.offset + (k + 1) * count]
            ticket = (msg.run_id, int(msg.lease_id), row, 0, 1 if msg.held_out_protocol else int(msg.episodes))
            if msg.held_out_protocol:
                jobs.append(WorkerJob(ticket, HeldOutJob(ids[row], msg.held_out_protocol, group.task, int(msg.seed),
                                                         arch, row_params, msg.activation, int(msg.episodes), fast,
                                                         group.task_index)))
            else:
                jobs.append(WorkerJob(ticket, EvalJob(ids[row], group.task, arch, row_params, seeds), settings))
    return jobs


class Answer(NamedTuple):
    """A reply to give: rows ``rows`` of lease ``msg`` (some or all of its individuals), their ``results``, and the
    seconds since the lease's first job went to a worker."""

    msg: object
    rows: list[int]
    results: list[EvalResult]
    seconds: float


@dataclass
class _Row:
    """One individual of a lease in progress: its whole job, the episode ranges not handed out, those out, and the
    results that came back (by first episode)."""

    whole: WorkerJob
    episodes: int
    unassigned: deque = field(default_factory=deque)
    out: dict[int, int] = field(default_factory=dict)
    """first episode -> episodes handed out from there."""
    results: dict[int, EvalResult] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.unassigned = deque([(0, self.episodes)])

    @property
    def cuttable(self) -> bool:
        return self.whole.settings is not None and self.episodes > 1  # a held-out policy runs as one job

    @property
    def left(self) -> int:
        """Episodes not handed out."""
        return sum(count for _, count in self.unassigned)

    @property
    def done(self) -> bool:
        return not self.unassigned and not self.out

    def _whole_next(self, size: int) -> bool:
        """Whether the next take of ``size`` episodes is the whole job, untouched."""
        return self.unassigned[0] == (0, self.episodes) and (size >= self.episodes or not self.cuttable)

    def next_steps(self, size: int) -> int:
        """The env steps (at most) of the job the next take of ``size`` episodes hands out."""
        if self._whole_next(size):
            return job_steps(self.whole)
        return min(size, self.unassigned[0][1]) * self.whole.settings.steps

    def take(self, size: int) -> WorkerJob:
        """The next ``size`` episodes (at least one; the whole job when that is all of them, untouched)."""
        if self._whole_next(size):
            self.unassigned.popleft()
            self.out[0] = self.episodes
            return self.whole
        first, count = self.unassigned.popleft()
        n = min(size, count)
        if n < count:
            self.unassigned.appendleft((first + n, count - n))
        self.out[first] = n
        return WorkerJob((*self.whole.ticket[:3], first, n), replace(self.whole.job, episodes=(first, n)),
                         self.whole.settings)

    def _outstanding(self, first: int, count: int) -> bool:
        """Whether exactly these episodes are out (a range given back and handed out again, cut otherwise, is not
        the one its old ticket names)."""
        return self.out.get(first) == count

    def record(self, first: int, count: int, result: EvalResult) -> bool:
        if not self._outstanding(first, count):
            return False
        del self.out[first]
        self.results[first] = result
        return True

    def give_back(self, first: int, count: int) -> None:
        if self._outstanding(first, count):
            self.out.pop(first)
            self.unassigned.appendleft((first, count))

    def answer(self) -> EvalResult:
        """Its result: the whole job's (the one result that covers every episode is the whole job's: a chunk is
        always fewer), or its chunks' assembled in episode order."""
        if len(self.results) == 1:
            return self.results[0]
        return assemble([self.results[first] for first in sorted(self.results)])


@dataclass
class LeaseInProgress:
    """A lease taken from the queue: per individual, what is handed out and what came back, which rows were
    answered (and when last), and when its first job was handed out (None: not yet; its clock starts then)."""

    msg: object
    rows: list[_Row]
    started: float | None = None
    answered: set[int] = field(default_factory=set)
    last_answer: float = 0.0

    @property
    def key(self) -> tuple[str, int]:
        return self.msg.run_id, int(self.msg.lease_id)

    @property
    def done(self) -> bool:
        return all(row.done for row in self.rows)

    @property
    def left(self) -> int:
        return sum(row.left for row in self.rows)

    def take(self, size: int, max_steps: float, now: float) -> WorkerJob | None:
        """The next job of ``size`` episodes, or None when every row is handed out or that job is longer than
        ``max_steps`` (nothing taken)."""
        row = next((r for r in self.rows if r.unassigned), None)
        if row is None or row.next_steps(size) > max_steps:
            return None
        if self.started is None:
            self.started = self.last_answer = now
        return row.take(size)

    def ready(self) -> list[int]:
        """Rows whose every episode is back and that were not answered yet."""
        return [i for i, row in enumerate(self.rows) if i not in self.answered and row.done]


class LeaseIntake:
    """See the module docstring.

    Args:
        evaluator_id: this evaluator's id (a lease for another is refused).
        max_queue: most leases queued per worker; more are refused.
        max_parameters: the largest lease (float32 values) read.
        bound_run: ``bound_run(run)`` the run this evaluator works for, given a lease's run (its claim binding).
        fast: step the envs through :mod:`amfea_ros.envs.fast`.
        workers: the evaluator's workers. While there are fewer episodes left to hand out than ``workers`` whole
            individuals hold, individuals are cut into chunks of episodes, each of the episodes left over the
            workers (guided self-scheduling, Polychronopoulos & Kuck 1987): a host's workers stay busy to the end
            of a generation, however few individuals it holds, with few jobs while it holds many.
        on_stale: ``on_stale(count, text)`` when a new run's first lease drops the old run's queued ones, or parked
            leases expire.
        park_s: how long a lease of another run than ``bound_run`` gives is kept (the claim lease): an evaluator that
            heard a refused evolver's claim before the owner's follows the owner once its claim arrives, and takes up
            the owner's leases that came in between instead of leaving them to time out at the evolver.
        clock: seconds, for each lease's evaluation time and the parked leases' age.
    """

    def __init__(self, evaluator_id: str, max_queue: int, max_parameters: int, *,
                 bound_run: Callable[[str], str] = lambda run: run, fast: bool = True, workers: int = 1,
                 on_stale: Callable[[int, str], None] = lambda count, text: None, park_s: float = 0.0,
                 clock: Callable[[], float] = time.perf_counter):
        self.evaluator_id, self.max_queue, self.max_parameters = evaluator_id, max_queue, max_parameters
        self.bound_run, self.fast, self.on_stale, self.clock = bound_run, fast, on_stale, clock
        self.workers, self.park_s = workers, park_s
        self.queue: deque = deque()
        self.parked: deque = deque()  # (lease, when it came) of runs this evaluator does not follow (yet)
        self.active: list[LeaseInProgress] = []
        self.run_id = ""
        self.done_leases: set[tuple[str, int]] = set()  # (run#start, lease id): single use

    # -- taking leases ----------------------------------------------------------------------------------------------
    def offer(self, msg) -> Problem | None:
        """Queue a (MAC-checked) GenotypeBatch, or park it (another run's, while there is room), or say why not; a
        refused lease changes nothing."""
        key = (msg.run_id, int(msg.lease_id))
        if key in self.done_leases:
            return "replayed", f"lease {msg.lease_id} of run {msg.run_id[:80]!r} was done"
        if msg.evaluator_id != self.evaluator_id:  # only on a topic shared by two ids with the same slug
            return "not_addressed_here", f"lease {msg.lease_id} is for {msg.evaluator_id!r}"
        problem = validate_lease(msg, self.max_parameters)
        if problem:
            return problem[0], f"lease {msg.lease_id}: {problem[1]}"
        if any((m.run_id, int(m.lease_id)) == key for m, _ in self.parked):
            return "duplicate_lease", f"lease {msg.lease_id} is already parked"
        run = self.bound_run(run_of(msg.run_id))
        if run_of(msg.run_id) != run:
            if len(self.parked) < self.max_queue * self.workers and self.park_s > 0:
                self.parked.append((msg, self.clock()))
                return None
            return "foreign_run", (f"lease {msg.lease_id} of run {msg.run_id[:80]!r}: this evaluator works for "
                                   f"run {run[:80]!r}")
        return self._take(msg, key)

    def _take(self, msg, key: tuple[str, int]) -> Problem | None:
        if msg.run_id != self.run_id:
            self._new_run(msg.run_id)
        if any((m.run_id, int(m.lease_id)) == key for m in self.queue) or any(a.key == key for a in self.active):
            return "duplicate_lease", f"lease {msg.lease_id} is already queued"
        if len(self.queue) >= self.max_queue * self.workers:
            return "queue_full", f"lease {msg.lease_id}: {len(self.queue)} leases queued"
        self.queue.append(msg)
        return None

    def _unpark(self) -> None:
        """Parked leases of the run this evaluator follows now are taken; those older than ``park_s`` dropped."""
        now, kept, expired = self.clock(), deque(), []
        for msg, since in self.parked:
            if run_of(msg.run_id) == self.bound_run(run_of(msg.run_id)):
                if self._take(msg, (msg.run_id, int(msg.lease_id))) is None:
                    continue
            if now - since <= self.park_s:
                kept.append((msg, since))
            else:
                expired.append(msg)
        self.parked = kept
        if expired:
            self.on_stale(len(expired), f"dropped {len(expired)} leases of run {expired[0].run_id[:80]!r} parked for "
                                        f"{self.park_s:g} s: this evaluator follows run {self.run_id[:80]!r}")

    def _new_run(self, run_id: str) -> None:
        if self.run_id:
            stale = [m for m in self.queue if m.run_id != run_id]
            self.queue = deque(m for m in self.queue if m.run_id == run_id)
            if stale:
                self.on_stale(len(stale), f"new run {run_id}: dropped {len(stale)} queued leases of run "
                                          f"{self.run_id}")
        self.run_id = run_id

    # -- work -------------------------------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return bool(self.queue or self.active)

    @property
    def current_lease(self) -> int:
        """The oldest lease being evaluated (0: none), for the heartbeat."""
        return int(self.active[0].msg.lease_id) if self.active else 0

    def next_job(self, max_steps: float = math.inf) -> WorkerJob | None:
        """The next job to run: rows of the leases in progress first, in lease order; else a queued lease's. Its
        size is the episodes left to hand out (queued leases included) over the workers, at least one episode; a
        whole individual when that covers it. None when there is none, or when the next one is longer than
        ``max_steps`` env steps (what the workers take now): nothing is taken then, so a lease's clock starts when
        its first job goes to a worker, never while it waits for one."""
        if self.parked:
            self._unpark()
        size, now = max(1, -(-self.episodes_left // self.workers)), self.clock()
        for lease in self.active:
            if any(row.unassigned for row in lease.rows):
                return lease.take(size, max_steps, now)
        if not self.queue:
            return None
        msg = self.queue.popleft()
        rows = [_Row(job, int(msg.episodes) if job.settings is not None else 1) for job in lease_jobs(msg, self.fast)]
        lease = LeaseInProgress(msg, rows)
        self.active.append(lease)
        return lease.take(size, max_steps, now)

    @property
    def episodes_left(self) -> int:
        """Episodes not handed out yet, of the leases in progress and those queued (a held-out policy counts as one)."""
        queued = sum(len(m.individual_ids) * (1 if m.held_out_protocol else int(m.episodes)) for m in self.queue)
        return queued + sum(lease.left for lease in self.active)

    def _lease(self, ticket: tuple) -> LeaseInProgress | None:
        return next((a for a in self.active if a.key == ticket[:2]), None)

    def record(self, ticket: tuple, result: EvalResult) -> bool:
        """A job's result; False (ignored) for a lease no longer in progress or episodes not out (answered
        already, or given back)."""
        lease = self._lease(ticket)
        row, first, count = ticket[2:]
        return lease is not None and lease.rows[row].record(first, count, result)

    def give_back(self, job: WorkerJob) -> None:
        """A job that did not finish (its worker died, or a stop interrupted it) runs again first."""
        lease = self._lease(job.ticket)
        if lease is not None:
            row, first, count = job.ticket[2:]
            lease.rows[row].give_back(first, count)

    def withdraw(self) -> int:
        """Every lease queued or in progress dropped, never answered (the evaluator leaves its run: the evolver
        leases their individuals again once it counts this evaluator gone); returns how many."""
        dropped = [*self.queue, *(a.msg for a in self.active), *(m for m, _ in self.parked)]
        self.done_leases.update((m.run_id, int(m.lease_id)) for m in dropped)  # a replay of one is refused
        self.queue.clear()
        self.active.clear()
        self.parked.clear()
        return len(dropped)

    def answers(self, period_s: float = 0.0, worth: float | None = None) -> list[Answer]:
        """The replies to give now, a lease at a time: the individuals whose evaluation is complete and that were not
        answered, when their lease is complete (it is then taken out, each lease once), when the host's complete
        unanswered individuals, over all its leases, are half of what it holds unanswered and at least a worker's
        worth (as many as the workers: the room the evolver waits for before it leases this host more; half, so that
        the next lease comes while the other half runs, in a few messages a generation rather than one an answer),
        or when ``period_s`` has passed since the lease's last answer (or its start): a lease of many individuals is
        answered as it goes, and a host that dies mid-lease loses only what it had not answered. ``worth``: that
        number of rows in place of those.

        The worth is counted over all the leases: a host holding several small leases, each partly done, has its
        workers' room to offer as much as one holding a single large lease (counted a lease at a time, none
        reached it, and the evolver leased nothing while the workers ran dry)."""
        now, out = self.clock(), []
        if worth is None:
            held = (sum(len(lease.rows) - len(lease.answered) for lease in self.active)
                    + sum(len(m.individual_ids) for m in self.queue))
            worth = max(self.workers, held // 2)
        ready = {lease.key: lease.ready() for lease in self.active}
        enough = sum(map(len, ready.values())) >= worth
        for lease in list(self.active):
            rows = ready[lease.key]
            if lease.done:
                self.active.remove(lease)
                self.done_leases.add(lease.key)
            elif not rows or (not enough and now - lease.last_answer < period_s):
                continue
            if rows:
                lease.answered.update(rows)
                lease.last_answer = now
                out.append(Answer(lease.msg, rows, [lease.rows[i].answer() for i in rows], now - lease.started))
        return out

    def completed(self) -> list[Answer]:
        """The leases complete now (each once), with the rows not answered before: :meth:`answers` without partial
        replies."""
        return self.answers(math.inf, math.inf)
