"""The evaluator's side of a lease, without ROS: which leases it takes, the jobs they become, the replies they give.

:class:`LeaseIntake` refuses what must not be evaluated (replays, leases for another evaluator or another run,
malformed ones, duplicates, a full queue), queues the rest, cuts each lease into one job per individual (or per
held-out policy) and assembles the results in the lease's order, whoever ran them and in whatever order they came
back. A job given back (its worker died) runs again; a result arrives for each row exactly once. Messages are read
by their fields only, as in :mod:`.scheduler`, so all of this is tested without rclpy.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..envs import EvalJob, EvalResult, EvalSettings, HeldOutJob
from ..envs.rollout import assemble
from ..envs.workers import WorkerJob
from ..policy.mlp import param_count
from ..transport.convert import from_field
from .ownership import run_of
from .scheduler import Problem, validate_lease


def chunks(episodes: int, split: int) -> list[tuple[int, int]]:
    """``(first, count)`` of each of at most ``split`` near-equal chunks of ``episodes`` episodes."""
    n = max(1, min(split, episodes))
    bounds = [episodes * i // n for i in range(n + 1)]
    return [(bounds[i], bounds[i + 1] - bounds[i]) for i in range(n)]


def lease_jobs(msg, fast: bool, split: int = 1) -> list[list[WorkerJob]]:
    """Per individual of a (validated) lease, its jobs, ticketed ``(run_id, lease_id, row, chunk)``: one, or with
    ``split`` > 1 its E episodes in up to ``split`` chunks that workers run side by side (a held-out policy is one
    job)."""
    arch = tuple(int(a) for a in from_field(msg.architecture, np.uint32))
    params = from_field(msg.parameters, np.float32).reshape(len(msg.individual_ids), param_count(arch))
    jobs = []
    for row, individual in enumerate(int(i) for i in msg.individual_ids):
        ticket = (msg.run_id, int(msg.lease_id), row)
        if msg.held_out_protocol:
            jobs.append([WorkerJob((*ticket, 0), HeldOutJob(individual, msg.held_out_protocol, msg.task,
                                                            int(msg.seed), arch, params[row], msg.activation,
                                                            int(msg.episodes), fast, int(msg.task_index)))])
            continue
        seeds = tuple(int(s) for s in msg.episode_seeds) or None
        parts = chunks(int(msg.episodes), split)
        jobs.append([WorkerJob((*ticket, c), EvalJob(individual, msg.task, arch, params[row], seeds,
                                                     None if len(parts) == 1 else part), EvalSettings.from_message(msg))
                     for c, part in enumerate(parts)])
    return jobs


@dataclass
class LeaseInProgress:
    """A lease taken from the queue: its jobs (per individual, per chunk), those not yet handed out, the results so
    far."""

    msg: object
    jobs: list[list[WorkerJob]]
    started: float
    pending: deque = field(default_factory=deque)
    """``(row, chunk)`` not handed out (or given back)."""
    results: list[list[EvalResult | None]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.pending = deque((row, c) for row, parts in enumerate(self.jobs) for c in range(len(parts)))
        self.results = [[None] * len(parts) for parts in self.jobs]

    @property
    def key(self) -> tuple[str, int]:
        return self.msg.run_id, int(self.msg.lease_id)

    @property
    def done(self) -> bool:
        return all(r is not None for parts in self.results for r in parts)

    def take(self) -> WorkerJob:
        row, chunk = self.pending.popleft()
        return self.jobs[row][chunk]

    def answers(self) -> list[EvalResult]:
        """Each individual's result, its chunks assembled (a held-out job or a whole individual is one result)."""
        out = []
        for jobs, parts in zip(self.jobs, self.results, strict=True):
            whole = len(jobs) == 1 and (jobs[0].settings is None or jobs[0].job.episodes is None)
            out.append(parts[0] if whole else assemble(parts))
        return out


class LeaseIntake:
    """See the module docstring.

    Args:
        evaluator_id: this evaluator's id (a lease for another is refused).
        max_queue: most leases queued per worker (``split``); more are refused.
        max_parameters: the largest lease (float32 values) read.
        bound_run: ``bound_run(run)`` the run this evaluator works for, given a lease's run (its claim binding).
        fast: step the envs through :mod:`amfea_ros.envs.fast`.
        split: the most chunks an individual's episodes are cut into (its evaluator's workers: one individual of
            many episodes then keeps them all busy).
        on_stale: ``on_stale(count, text)`` when a new run's first lease drops the old run's queued ones.
        clock: seconds, for each lease's evaluation time.
    """

    def __init__(self, evaluator_id: str, max_queue: int, max_parameters: int, *,
                 bound_run: Callable[[str], str] = lambda run: run, fast: bool = True, split: int = 1,
                 on_stale: Callable[[int, str], None] = lambda count, text: None,
                 clock: Callable[[], float] = time.perf_counter):
        self.evaluator_id, self.max_queue, self.max_parameters = evaluator_id, max_queue, max_parameters
        self.bound_run, self.fast, self.on_stale, self.clock = bound_run, fast, on_stale, clock
        self.split = split
        self.queue: deque = deque()
        self.active: list[LeaseInProgress] = []
        self.run_id = ""
        self.done_leases: set[tuple[str, int]] = set()  # (run#start, lease id): single use

    # -- taking leases ----------------------------------------------------------------------------------------------
    def offer(self, msg) -> Problem | None:
        """Queue a (MAC-checked) GenotypeBatch, or say why not; a refused lease changes nothing."""
        key = (msg.run_id, int(msg.lease_id))
        if key in self.done_leases:
            return "replayed", f"lease {msg.lease_id} of run {msg.run_id[:80]!r} was done"
        if msg.evaluator_id != self.evaluator_id:  # only on a topic shared by two ids with the same slug
            return "not_addressed_here", f"lease {msg.lease_id} is for {msg.evaluator_id!r}"
        problem = validate_lease(msg, self.max_parameters)
        if problem:
            return problem[0], f"lease {msg.lease_id}: {problem[1]}"
        run = self.bound_run(run_of(msg.run_id))
        if run_of(msg.run_id) != run:
            return "foreign_run", (f"lease {msg.lease_id} of run {msg.run_id[:80]!r}: this evaluator works for "
                                   f"run {run[:80]!r}")
        if msg.run_id != self.run_id:
            self._new_run(msg.run_id)
        if any((m.run_id, int(m.lease_id)) == key for m in self.queue) or any(a.key == key for a in self.active):
            return "duplicate_lease", f"lease {msg.lease_id} is already queued"
        if len(self.queue) >= self.max_queue * self.split:
            return "queue_full", f"lease {msg.lease_id}: {len(self.queue)} leases queued"
        self.queue.append(msg)
        return None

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

    def next_job(self) -> WorkerJob | None:
        """The next job to run: rows of the leases in progress first, in lease order; else a queued lease's."""
        for lease in self.active:
            if lease.pending:
                return lease.take()
        if not self.queue:
            return None
        msg = self.queue.popleft()
        lease = LeaseInProgress(msg, lease_jobs(msg, self.fast, self.split), self.clock())
        self.active.append(lease)
        return lease.take()

    def _lease(self, ticket: tuple) -> LeaseInProgress | None:
        return next((a for a in self.active if a.key == ticket[:2]), None)

    def record(self, ticket: tuple, result: EvalResult) -> bool:
        """A job's result; False (ignored) for a lease no longer in progress or a row already answered."""
        lease = self._lease(ticket)
        row, chunk = ticket[2:]
        if lease is None or lease.results[row][chunk] is not None:
            return False
        lease.results[row][chunk] = result
        return True

    def give_back(self, job: WorkerJob) -> None:
        """A job that did not finish (its worker died, or a stop interrupted it) runs again first."""
        lease = self._lease(job.ticket)
        row, chunk = job.ticket[2:]
        if lease is not None and lease.results[row][chunk] is None:
            lease.pending.appendleft((row, chunk))

    def withdraw(self) -> int:
        """Every lease queued or in progress dropped, never answered (the evaluator leaves its run: the evolver
        leases their individuals again once it counts this evaluator gone); returns how many."""
        dropped = [*self.queue, *(a.msg for a in self.active)]
        self.done_leases.update((m.run_id, int(m.lease_id)) for m in dropped)  # a replay of one is refused
        self.queue.clear()
        self.active.clear()
        return len(dropped)

    def completed(self) -> list[tuple[object, list[EvalResult], float]]:
        """Leases whose every row has its result, taken out: ``(msg, results, seconds)``, each once."""
        out = []
        for lease in [a for a in self.active if a.done]:
            self.active.remove(lease)
            self.done_leases.add(lease.key)
            out.append((lease.msg, lease.answers(), self.clock() - lease.started))
        return out
