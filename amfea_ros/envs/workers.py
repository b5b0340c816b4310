"""Worker processes for one evaluator: a pool that is not a DDS participant, with a few jobs per worker in flight.

An evaluator node with ``workers`` W > 0 runs its leases' individuals on W processes of this pool (a host is then one
participant however many cores it has). Unlike :class:`.pool.EvaluatorPool` (the runner's, one evaluation setting
per pool, blocking), this one

- takes jobs of any lease's settings (each worker keeps a :class:`.rollout.TaskEvaluator` per setting, and its envs);
- never blocks its caller: :meth:`WorkerProcesses.submit` hands a job to a worker with room, :meth:`collect` returns
  what finished, and a reader thread calls ``wake`` when something did (the node's spin loop then wakes at once);
- keeps ``depth`` jobs a worker in flight (2 by default): a worker's next job already waits in it when it finishes
  one, so it steps on while its result goes to the node and the node hands it another. With one job a
  worker, every worker waited through that round trip after each job, which is much of a short episode's time;
- keeps a queue of short jobs of its own (:data:`WAITING_PER_WORKER` a worker) that its reader thread hands to a
  worker the moment one has room, and wakes the node only when the queue runs low, a worker has nothing to do, or
  a worker was lost: the node's loop turns once for several results instead of once for each (each turn rebuilds
  rclpy's wait set, in Python, on the cores the workers step on);
- knows which jobs each worker holds: a worker that dies (kill -9, out of memory) is replaced, and the jobs it held
  are returned by :meth:`collect` as lost, to be run again; the other workers go on.

Workers ignore SIGINT (a terminal's Ctrl-C is the node's to handle) and die with the process that made them.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.heap import Arena

import numpy as np

from .held_out import HeldOutJob
from .metaworld_env import EPISODE_STEPS
from .pool import WORKER_CONTEXT, EvalJob, _die_with, evaluate_job
from .rollout import FAULT_FITNESS, EvalResult, EvalSettings, TaskEvaluator


@dataclass(frozen=True)
class WorkerJob:
    """One individual of a lease (or one held-out policy), with what its worker needs to evaluate it."""

    ticket: tuple
    """Returned with the result: which lease and which row (the caller's own key)."""
    job: EvalJob | HeldOutJob
    settings: EvalSettings | None = None
    """The lease's evaluation settings (None for a held-out job, which carries its protocol)."""


PIPELINED_STEPS = 2_000
"""A job of at most this many env steps may wait in a worker behind the one it runs (a few tens of milliseconds
here, the order of a round trip through the node); a longer one goes only to an idle worker, so that a generation's
tail, or a set of held-out policies, is not left queued on one worker while another idles for a job's length."""


WAITING_PER_WORKER = 4
"""Short jobs (at most :data:`PIPELINED_STEPS`) a pool of worker processes queues a worker, beyond the ``depth`` its
workers hold: the node refills the queue when it is down to one a worker, so it is woken about once for every
``WAITING_PER_WORKER - 1`` results a worker."""


def job_episodes(work: WorkerJob) -> tuple[int, int]:
    """The episodes ``work`` runs (a chunk's or all of them) and the steps each runs at most."""
    job = work.job
    if isinstance(job, HeldOutJob):
        return job.episodes, EPISODE_STEPS
    return (job.episodes[1] if job.episodes is not None else work.settings.episodes), work.settings.steps


def job_steps(work: WorkerJob) -> int:
    """The env steps ``work`` runs at most."""
    episodes, steps = job_episodes(work)
    return episodes * steps


class LocalEvaluators:
    """One :class:`TaskEvaluator` per evaluation setting, built on first use and kept with its envs."""

    def __init__(self, fast: bool) -> None:
        self.fast = fast
        self.by_settings: dict[EvalSettings, TaskEvaluator] = {}

    @property
    def cached_envs(self) -> int:
        return sum(e.cached_envs for e in self.by_settings.values())

    def run(self, work: WorkerJob, tick=None) -> EvalResult:
        """Evaluate one job. A held-out job's fitness is its mean return; a fault of its env is a faulty result,
        not an exception (a training evaluation reports its own faults in its result)."""
        job = work.job
        if isinstance(job, HeldOutJob):
            try:
                r = evaluate_job(None, job, tick)
            except Exception as exc:  # a fault of the env must not take the evaluator down
                return EvalResult(FAULT_FITNESS, 0.0, 0, [], 0.0, f"{type(exc).__name__}: {exc}")
            return EvalResult(r.mean_return, r.success, r.steps, [], r.seconds)
        evaluator = self.by_settings.get(work.settings)
        if evaluator is None:
            evaluator = self.by_settings[work.settings] = TaskEvaluator(work.settings, fast=self.fast)
        return evaluate_job(evaluator, job, tick)


PARAMETER_SLOT_BYTES = 4 << 20
"""A worker's room for one job's parameters (1 M float32) in memory it shares with the node, ``depth`` of them: a
job's parameters are copied there and only the rest of the job (a few hundred bytes) goes through the pipe, instead
of a network's weights pickled, written through a pipe in 64 KiB pieces and read by a thread that waits for the
worker's lock between each. Larger parameters go whole through the pipe. Pages never written take no memory."""


def _in_slot(work: WorkerJob, slots: Arena, index: int) -> tuple[WorkerJob, tuple | None]:
    """``work`` to send and where its parameters are: without them, copied into slot ``index``, where they fit."""
    params = getattr(work.job, "params", None)
    if not isinstance(params, np.ndarray) or params.nbytes > PARAMETER_SLOT_BYTES:
        return work, None
    where = (index * PARAMETER_SLOT_BYTES, params.dtype.str, params.shape)
    np.copyto(_slot_view(slots, where), params)
    return _with_params(work, None), where


def _with_params(work: WorkerJob, params: np.ndarray | None) -> WorkerJob:
    return dataclasses.replace(work, job=dataclasses.replace(work.job, params=params))


def _slot_view(slots: Arena, where: tuple) -> np.ndarray:
    offset, dtype, shape = where
    return np.ndarray(shape, dtype=np.dtype(dtype), buffer=slots.buffer, offset=offset)


def _worker_main(jobs: Connection, results: Connection, fast: bool, parent: int, slots: Arena) -> None:
    """A worker: its jobs in the order they come, a result back for each. A thread of its own takes them off the
    pipe as they come, so that the node that sends one never waits for the job before it to end (a job whose
    parameters do not fit a slot is larger than a pipe's buffer: a send to a worker that read only between jobs
    blocked the node for a whole episode). A job's parameters are copied out of its slot when it starts."""
    _die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    local = LocalEvaluators(fast)
    inbox: queue.SimpleQueue = queue.SimpleQueue()

    def receive() -> None:
        while True:
            try:
                inbox.put(jobs.recv())
            except (EOFError, OSError):  # the pool closed
                inbox.put(None)
                return

    threading.Thread(target=receive, name="jobs", daemon=True).start()
    while (item := inbox.get()) is not None:
        work, where = item
        if where is not None:
            work = _with_params(work, _slot_view(slots, where).copy())
        results.send((work.ticket, local.run(work), local.cached_envs))


@dataclass(eq=False)
class _Worker:
    process: mp.Process
    jobs: Connection
    results: Connection
    slots: Arena
    """Its :data:`PARAMETER_SLOT_BYTES` slots, ``depth`` of them."""
    held: deque[WorkerJob] = field(default_factory=deque)
    """The jobs sent to it and not answered, in the order it runs them (it answers them in that order)."""
    slot_of: deque[int] = field(default_factory=deque)
    """The slot each of :attr:`held` uses, in the same order."""
    envs: int = 0
    """The envs it has built (it reports the count with each result)."""


class WorkerProcesses:
    """``count`` worker processes; see the module docstring. Use as a context manager or :meth:`close` it."""

    def __init__(self, count: int, *, fast: bool = True, wake=lambda: None, depth: int = 2,
                 waiting_per_worker: int = WAITING_PER_WORKER) -> None:
        if count < 1 or depth < 1 or waiting_per_worker < 0:
            raise ValueError(f"a worker pool needs at least one worker and one job a worker, and a queue of zero or "
                             f"more, got {count}, {depth}, {waiting_per_worker}")
        self.fast, self.wake, self.depth = fast, wake, depth
        self.waiting_limit = waiting_per_worker * count
        self._ctx = WORKER_CONTEXT
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._waiting: deque[WorkerJob] = deque()
        """Short jobs given to the pool and not yet to a worker, in the order they came."""
        self._closed = False
        self.restarts = 0
        self._workers = [self._start() for _ in range(count)]
        self._reader = threading.Thread(target=self._read, name="worker-results", daemon=True)
        self._reader.start()

    def _start(self) -> _Worker:
        jobs_r, jobs_w = self._ctx.Pipe(duplex=False)
        results_r, results_w = self._ctx.Pipe(duplex=False)
        slots = Arena(self.depth * PARAMETER_SLOT_BYTES)  # a file unlinked at once: nothing left by a kill -9
        process = self._ctx.Process(target=_worker_main, args=(jobs_r, results_w, self.fast, os.getpid(), slots),
                                    name="amfea-worker", daemon=True)
        process.start()
        jobs_r.close()
        results_w.close()
        return _Worker(process, jobs_w, results_r, slots)

    @property
    def count(self) -> int:
        return len(self._workers)

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids, in worker order."""
        return [w.process.pid for w in self._workers]

    def holding(self) -> dict[int, list[tuple]]:
        """Worker pid -> the tickets of the jobs it holds, the one it runs first."""
        with self._lock:
            return {w.process.pid: [job.ticket for job in w.held] for w in self._workers if w.held}

    @property
    def cached_envs(self) -> int:
        """The envs every worker has built (each builds its own)."""
        return sum(w.envs for w in self._workers)

    @property
    def busy(self) -> int:
        """Workers holding a job (running one)."""
        with self._lock:
            return sum(bool(w.held) for w in self._workers)

    @property
    def free(self) -> int:
        """Jobs the pool has room for: in its workers and in its queue."""
        with self._lock:
            return sum(self.depth - len(w.held) for w in self._workers) + self.waiting_limit - len(self._waiting)

    @property
    def waiting(self) -> int:
        """Jobs in the pool's queue, for no worker yet."""
        with self._lock:
            return len(self._waiting)

    def room(self) -> float:
        """The longest job (env steps) :meth:`submit` takes now: any while a live worker is idle,
        :data:`PIPELINED_STEPS` while a worker or the queue has room for it, else 0."""
        with self._lock:
            held = [len(w.held) for w in self._workers if w.process.is_alive()]
            queued = len(self._waiting)
        if 0 in held:
            return math.inf
        roomy = any(n < self.depth for n in held) or queued < self.waiting_limit
        return PIPELINED_STEPS if roomy else 0

    def submit(self, work: WorkerJob) -> bool:
        """Give ``work`` to the live worker that holds fewest jobs, an idle one first, or queue it for the first
        worker with room; False (and nothing done) when there is no room for it (:meth:`room`)."""
        with self._lock:
            if self._closed:
                return False
            idle = any(not w.held and w.process.is_alive() for w in self._workers)
            if not idle:
                if job_steps(work) > PIPELINED_STEPS:  # a long job goes only to an idle worker
                    return False
                if len(self._waiting) >= self.waiting_limit and not self._roomy():
                    return False
            self._waiting.append(work)
            self._dispatch()
        return True

    def drop_waiting(self) -> list[WorkerJob]:
        """Take back the jobs that no worker holds yet (the node leaves the run: their leases are dropped)."""
        with self._lock:
            jobs, self._waiting = list(self._waiting), deque()
        return jobs

    def _roomy(self) -> list[_Worker]:
        """Under the lock: the live workers that hold fewer than ``depth`` jobs."""
        return [w for w in self._workers if len(w.held) < self.depth and w.process.is_alive()]

    def _dispatch(self) -> None:
        """Under the lock: the queue's jobs to the live workers with room, fewest held first (a job longer than
        :data:`PIPELINED_STEPS` only to an idle one)."""
        while self._waiting:
            roomy = self._roomy()
            if not roomy:
                return
            w = min(roomy, key=lambda w: len(w.held))
            if w.held and job_steps(self._waiting[0]) > PIPELINED_STEPS:
                return
            work = self._waiting.popleft()
            slot = min(set(range(self.depth)) - set(w.slot_of))
            w.held.append(work)
            w.slot_of.append(slot)
            try:
                w.jobs.send(_in_slot(work, w.slots, slot))
            except (BrokenPipeError, OSError):  # died just now: the reader reports its jobs lost
                pass

    def collect(self) -> tuple[list[tuple[tuple, EvalResult]], list[WorkerJob]]:
        """What finished since the last call: ``(ticket, result)`` pairs, and the jobs of workers that died (each
        once; their workers are already replaced)."""
        finished, lost = [], []
        while True:
            try:
                kind, item = self._done.get_nowait()
            except queue.Empty:
                return finished, lost
            (finished if kind == "done" else lost).append(item)

    def _read(self) -> None:
        """The reader thread: results and deaths as they happen; ``wake`` after each."""
        while not self._closed:
            with self._lock:
                watched = {w.results: w for w in self._workers}
                sentinels = {w.process.sentinel: w for w in self._workers}
            ready = wait([*watched, *sentinels], timeout=0.5)
            if self._closed:
                return
            for obj in ready:
                worker = watched.get(obj) or sentinels.get(obj)
                if worker is None or worker not in self._workers:  # replaced already in this round
                    continue
                if obj is worker.results and worker.results.poll():
                    try:
                        ticket, result, envs = worker.results.recv()
                    except (EOFError, OSError):
                        self._replace(worker)
                        continue
                    with self._lock:
                        worker.envs = envs
                        for k, job in enumerate(worker.held):  # the first, as it runs them in order
                            if job.ticket == ticket:
                                del worker.held[k]
                                del worker.slot_of[k]
                                break
                        self._dispatch()
                        # the node is needed when the queue is low (to refill it) or a worker has nothing to do
                        # (the work in hand is ending: its answers are due); otherwise the results wait for then
                        needed = len(self._waiting) <= len(self._workers) or any(not w.held for w in self._workers)
                    self._done.put(("done", (ticket, result)))
                    if needed:
                        self.wake()
                elif not worker.process.is_alive() and not worker.results.poll():
                    self._replace(worker)

    def _replace(self, worker: _Worker) -> None:
        with self._lock:
            if worker not in self._workers or self._closed:
                return
            index = self._workers.index(worker)
            jobs, worker.held, worker.slot_of = list(worker.held), deque(), deque()
            for conn in (worker.jobs, worker.results):
                conn.close()
            worker.process.join(timeout=1)
            self._workers[index] = self._start()
            self.restarts += 1
            self._dispatch()
        for job in jobs:
            self._done.put(("lost", job))
        self.wake()

    def close(self) -> None:
        """Stop every worker now (a job in flight is abandoned: the caller is stopping)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            workers = list(self._workers)
        for w in workers:
            if w.process.is_alive():
                w.process.kill()
        for w in workers:
            w.process.join(timeout=5)
            w.jobs.close()
            w.results.close()
        self._reader.join(timeout=2)

    def __enter__(self) -> WorkerProcesses:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SimulatedWorkers:
    """:class:`WorkerProcesses`' interface for ``count`` simulated workers whose episodes are waits of ``episode_s``
    seconds, with a made-up fitness (minus the squared norm of the parameters: deterministic, cheap). For measuring a
    fleet's scheduling, traffic and utilisation without Metaworld (``benchmarks/fleet.py``); never for a run's
    results. Each job's busy interval (wall-clock start and end) is kept in :attr:`intervals`.

    The workers are a schedule, not threads: one thread ends each job at its time, and a worker that ends one starts
    the next one waiting for it at that instant (as a worker process with its next job in hand). So a host of a
    hundred workers costs one thread, and 10,000 workers fit on a small machine. Each worker holds up to ``depth``
    jobs, as :class:`WorkerProcesses`."""

    restarts = 0
    cached_envs = 0

    def __init__(self, count: int, episode_s: float, *, wake=lambda: None, depth: int = 2) -> None:
        if count < 1 or episode_s <= 0 or depth < 1:
            raise ValueError(f"simulated workers need count >= 1, episode_s > 0 and depth >= 1, got {count}, "
                             f"{episode_s}, {depth}")
        self.count, self.episode_s, self.wake, self.depth = count, episode_s, wake, depth
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self._changed = threading.Condition()
        self._running: list[tuple[float, int, float, WorkerJob]] = []  # a heap: (end, sequence, start, job)
        self._waiting: deque[WorkerJob] = deque()
        self._sequence = 0
        self._closed = False
        self.intervals: list[tuple[float, float]] = []
        self._clock = threading.Thread(target=self._end_jobs, name="simulated-workers", daemon=True)
        self._clock.start()

    @property
    def busy(self) -> int:
        with self._changed:
            return len(self._running)

    @property
    def free(self) -> int:
        """Jobs the workers have room for: ``depth`` a worker."""
        with self._changed:
            return self.count * self.depth - len(self._running) - len(self._waiting)

    def room(self) -> float:
        """As :meth:`WorkerProcesses.room` (the waiting jobs spread over the busy workers)."""
        with self._changed:
            running, waiting = len(self._running), len(self._waiting)
        if running < self.count:
            return math.inf
        return PIPELINED_STEPS if running + waiting < self.count * self.depth else 0

    def submit(self, work: WorkerJob) -> bool:
        with self._changed:
            if len(self._running) + len(self._waiting) >= self.count * self.depth:
                return False
            if len(self._running) < self.count:
                self._start(work, time.time())
            elif job_steps(work) <= PIPELINED_STEPS:
                self._waiting.append(work)
            else:  # as WorkerProcesses: a long job only to an idle worker
                return False
            self._changed.notify()
        return True

    def drop_waiting(self) -> list[WorkerJob]:
        """As :meth:`WorkerProcesses.drop_waiting`."""
        with self._changed:
            jobs, self._waiting = list(self._waiting), deque()
        return jobs

    def _start(self, work: WorkerJob, start: float) -> None:
        end = start + self.episode_s * job_episodes(work)[0]
        heapq.heappush(self._running, (end, self._sequence, start, work))
        self._sequence += 1

    def _end_jobs(self) -> None:
        """The clock: ends each job when its time comes, and starts a worker's next job at that instant."""
        while True:
            with self._changed:
                while not self._closed and (not self._running or self._running[0][0] > time.time()):
                    self._changed.wait(self._running[0][0] - time.time() if self._running else None)
                if self._closed:
                    return
                end, _, start, work = heapq.heappop(self._running)
                self.intervals.append((start, end))
                if self._waiting:
                    self._start(self._waiting.popleft(), end)
            self._done.put(("done", (work.ticket, self._result(work, end - start))))
            self.wake()

    def _result(self, work: WorkerJob, seconds: float) -> EvalResult:
        (episodes, steps), params = job_episodes(work), work.job.params
        fitness = -float(np.sum(np.square(params, dtype=np.float64))) if params is not None else 0.0
        return EvalResult(fitness, 0.0, steps * episodes, [fitness] * episodes, seconds, "", [False] * episodes)

    def collect(self) -> tuple[list[tuple[tuple, EvalResult]], list[WorkerJob]]:
        finished = []
        while True:
            try:
                finished.append(self._done.get_nowait()[1])
            except queue.Empty:
                return finished, []

    def close(self) -> None:
        with self._changed:
            self._closed = True
            self._changed.notify()
        self._clock.join(timeout=2)
