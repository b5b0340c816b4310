"""Worker processes for one evaluator: a pool that is not a DDS participant, with one job per worker in flight.

An evaluator node with ``workers`` W > 0 runs its leases' individuals on W processes of this pool (a host is then one
participant however many cores it has). Unlike :class:`.pool.EvaluatorPool` (the runner's, one evaluation setting
per pool, blocking), this one

- takes jobs of any lease's settings (each worker keeps a :class:`.rollout.TaskEvaluator` per setting, and its envs);
- never blocks its caller: :meth:`WorkerProcesses.submit` hands a job to a free worker, :meth:`collect` returns what
  finished, and a reader thread calls ``wake`` when something did (the node's spin loop then wakes at once);
- knows which job each worker holds: a worker that dies (kill -9, out of memory) is replaced, and its one job is
  returned by :meth:`collect` as lost, to be run again; the other workers go on.

Workers ignore SIGINT (a terminal's Ctrl-C is the node's to handle) and die with the process that made them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import signal
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

import numpy as np

from .held_out import HeldOutJob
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


def _worker_main(jobs: Connection, results: Connection, fast: bool, parent: int) -> None:
    _die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    local = LocalEvaluators(fast)
    while True:
        try:
            work = jobs.recv()
        except EOFError:  # the pool closed
            return
        results.send((work.ticket, local.run(work), local.cached_envs))


@dataclass(eq=False)
class _Worker:
    process: mp.Process
    jobs: Connection
    results: Connection
    job: WorkerJob | None = None
    envs: int = 0
    """The envs it has built (it reports the count with each result)."""


class WorkerProcesses:
    """``count`` worker processes; see the module docstring. Use as a context manager or :meth:`close` it."""

    def __init__(self, count: int, *, fast: bool = True, wake=lambda: None) -> None:
        if count < 1:
            raise ValueError(f"a worker pool needs at least one worker, got {count}")
        self.fast, self.wake = fast, wake
        self._ctx = WORKER_CONTEXT
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._closed = False
        self.restarts = 0
        self._workers = [self._start() for _ in range(count)]
        self._reader = threading.Thread(target=self._read, name="worker-results", daemon=True)
        self._reader.start()

    def _start(self) -> _Worker:
        jobs_r, jobs_w = self._ctx.Pipe(duplex=False)
        results_r, results_w = self._ctx.Pipe(duplex=False)
        process = self._ctx.Process(target=_worker_main, args=(jobs_r, results_w, self.fast, os.getpid()),
                                    name="amfea-worker", daemon=True)
        process.start()
        jobs_r.close()
        results_w.close()
        return _Worker(process, jobs_w, results_r)

    @property
    def count(self) -> int:
        return len(self._workers)

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids, in worker order."""
        return [w.process.pid for w in self._workers]

    def holding(self) -> dict[int, tuple]:
        """Worker pid -> the ticket of the job it holds."""
        with self._lock:
            return {w.process.pid: w.job.ticket for w in self._workers if w.job is not None}

    @property
    def cached_envs(self) -> int:
        """The envs every worker has built (each builds its own)."""
        return sum(w.envs for w in self._workers)

    @property
    def busy(self) -> int:
        """Workers holding a job."""
        with self._lock:
            return sum(w.job is not None for w in self._workers)

    @property
    def free(self) -> int:
        return self.count - self.busy

    def submit(self, work: WorkerJob) -> bool:
        """Give ``work`` to a free worker; False (and nothing done) when every worker holds a job."""
        with self._lock:
            for w in self._workers:
                if w.job is None and w.process.is_alive():
                    w.job = work
                    try:
                        w.jobs.send(work)
                    except (BrokenPipeError, OSError):  # died just now: the reader reports the job lost
                        pass
                    return True
        return False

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
                        worker.job, worker.envs = None, envs
                    self._done.put(("done", (ticket, result)))
                    self.wake()
                elif not worker.process.is_alive() and not worker.results.poll():
                    self._replace(worker)

    def _replace(self, worker: _Worker) -> None:
        with self._lock:
            if worker not in self._workers or self._closed:
                return
            index = self._workers.index(worker)
            job, worker.job = worker.job, None
            for conn in (worker.jobs, worker.results):
                conn.close()
            worker.process.join(timeout=1)
            self._workers[index] = self._start()
            self.restarts += 1
        if job is not None:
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
    """:class:`WorkerProcesses`' interface on ``count`` threads whose episodes are waits of ``episode_s`` seconds,
    with a made-up fitness (minus the squared norm of the parameters: deterministic, cheap). For measuring a
    fleet's scheduling, traffic and utilisation without Metaworld (``benchmarks/fleet.py``); never for a run's
    results. Each job's busy interval (wall-clock start and end) is kept in :attr:`intervals`."""

    restarts = 0
    cached_envs = 0

    def __init__(self, count: int, episode_s: float, *, wake=lambda: None) -> None:
        from concurrent.futures import ThreadPoolExecutor

        if count < 1 or episode_s <= 0:
            raise ValueError(f"simulated workers need count >= 1 and episode_s > 0, got {count}, {episode_s}")
        self.count, self.episode_s, self.wake = count, episode_s, wake
        self._executor = ThreadPoolExecutor(count, thread_name_prefix="simulated-worker")
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._busy = 0
        self.intervals: list[tuple[float, float]] = []

    @property
    def busy(self) -> int:
        with self._lock:
            return self._busy

    @property
    def free(self) -> int:
        return self.count - self.busy

    def submit(self, work: WorkerJob) -> bool:
        with self._lock:
            if self._busy >= self.count:
                return False
            self._busy += 1
        self._executor.submit(self._run, work)
        return True

    def _run(self, work: WorkerJob) -> None:
        import time

        job = work.job
        if isinstance(job, HeldOutJob):
            episodes, steps, params = job.episodes, 500, job.params
        else:
            episodes = job.episodes[1] if job.episodes is not None else work.settings.episodes
            steps, params = work.settings.steps, job.params
        start = time.time()
        time.sleep(self.episode_s * episodes)
        fitness = -float(np.sum(np.square(params, dtype=np.float64))) if params is not None else 0.0
        result = EvalResult(fitness, 0.0, steps * episodes, [fitness] * episodes, time.time() - start, "",
                            [False] * episodes)
        with self._lock:
            self._busy -= 1
            self.intervals.append((start, time.time()))
        self._done.put(("done", (work.ticket, result)))
        self.wake()

    def collect(self) -> tuple[list[tuple[tuple, EvalResult]], list[WorkerJob]]:
        finished = []
        while True:
            try:
                finished.append(self._done.get_nowait()[1])
            except queue.Empty:
                return finished, []

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)
