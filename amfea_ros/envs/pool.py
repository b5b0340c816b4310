"""A pool of worker processes, each building its own Metaworld envs (envs do not pickle)."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

import numpy as np

from ..settings import EvaluatorSettings
from .held_out import HeldOutJob, HeldOutResult
from .rollout import EvalResult, EvalSettings, TaskEvaluator


@dataclass(frozen=True)
class EvalJob:
    """One individual to evaluate; ``key`` is returned with its result: the individual's id (``per_episode`` goals
    derive its goals from it)."""

    key: int
    task_name: str
    architecture: tuple[int, ...]
    params: np.ndarray
    episode_seeds: tuple[int, ...] | None = None
    episodes: tuple[int, int] | None = None
    """``(first, count)``: only these of the E episodes (a chunk); None: all."""
    record: bool = False
    """The result carries the episodes' transitions (for a learner)."""

    @property
    def episode_range(self) -> range | None:
        return None if self.episodes is None else range(self.episodes[0], self.episodes[0] + self.episodes[1])


_worker: TaskEvaluator | None = None


def _init_worker(settings: EvalSettings, fast: bool, parent: int | None = None) -> None:
    global _worker
    _die_with(parent)
    _worker = TaskEvaluator(settings, fast=fast)


WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
"""BLAS at one thread in a worker process (a worker is one core's work), where the user set no value of their own."""


class _WorkerProcess(mp.get_context("spawn").Process):
    """A spawned process that starts with :data:`WORKER_ENVIRONMENT`: its numpy reads the BLAS limits at import,
    before any code of its own runs, so they go into the environment it is started with, and only into that one (the
    parent's is as it was once the child has started)."""

    def start(self) -> None:
        before = {name: os.environ.get(name) for name in WORKER_ENVIRONMENT}
        try:
            for name, value in WORKER_ENVIRONMENT.items():
                os.environ.setdefault(name, value)
            super().start()
        finally:
            for name, value in before.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


class _WorkerContext(type(mp.get_context("spawn"))):
    Process = _WorkerProcess


WORKER_CONTEXT = _WorkerContext()
"""The multiprocessing context of every evaluation worker (the runner's pool and an evaluator's workers): spawn,
each child with :data:`WORKER_ENVIRONMENT`."""


def _die_with(parent: int | None) -> None:
    """A worker ends when the process that made the pool dies, however it dies (a kill -9 of the runner must not
    leave its workers behind): Linux's parent-death signal, and a check for a parent that died before it was set."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if parent is not None and os.getppid() != parent:
        os._exit(1)


def evaluate_job(evaluator: TaskEvaluator, job: EvalJob | HeldOutJob, tick=None) -> EvalResult | HeldOutResult:
    """The one evaluation of every worker (the runner's pool and an evaluator node's): a training job's episodes (a
    chunk of them where it names one) on ``evaluator``, or a held-out job by Metaworld's protocol. ``tick()`` is
    called as episodes (or held-out steps) go."""
    if isinstance(job, HeldOutJob):
        return job.run(tick)
    seeds = list(job.episode_seeds) if job.episode_seeds is not None else None
    return evaluator.evaluate(job.task_name, job.architecture, job.params, seeds, tick, job.key, job.episode_range,
                              job.record)


def _run_job(job: EvalJob | HeldOutJob) -> tuple[int, EvalResult | HeldOutResult]:
    return job.key, evaluate_job(_worker, job)


class EvaluatorPool:
    """Evaluate jobs on ``workers`` processes (``-1``: one per core; ``0``: in this process, no pool). Use as a
    context manager. ``fast=False`` evaluates on the stock Metaworld classes instead of :mod:`.fast` (same results,
    slower)."""

    def __init__(self, settings: EvalSettings, workers: int = EvaluatorSettings.workers, *,
                 fast: bool = EvaluatorSettings.fast_env) -> None:
        if workers < -1:
            raise ValueError(f"workers must be -1 (one per core), 0 (in process) or more, got {workers}")
        self.settings = settings
        self.workers = (os.cpu_count() or 1) if workers == -1 else int(workers)
        self._local = TaskEvaluator(settings, fast=fast) if self.workers == 0 else None
        self._executor = None
        if self.workers > 0:
            self._executor = ProcessPoolExecutor(self.workers, mp_context=WORKER_CONTEXT,
                                                 initializer=_init_worker, initargs=(settings, fast, os.getpid()))

    def imap(self, jobs: Sequence[EvalJob | HeldOutJob]) -> Iterator[tuple[int, EvalResult | HeldOutResult]]:
        """Results as they complete, ``(job.key, result)``, in completion order (training evaluations or held-out
        ones)."""
        if self._executor is None:
            for job in jobs:
                yield job.key, evaluate_job(self._local, job)
            return
        # Keep a bounded number in flight so parameters are not all pickled up front.
        queue, pending = list(jobs)[::-1], set()
        while queue or pending:
            while queue and len(pending) < 4 * self.workers:
                pending.add(self._executor.submit(_run_job, queue.pop()))
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def __enter__(self) -> EvaluatorPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
