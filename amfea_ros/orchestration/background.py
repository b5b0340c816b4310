"""Work the evolver's loop hands to a thread of its own, so that its own thread keeps reading heartbeats and replies
meanwhile: the next generation's offspring (breeding) and a complete record's files (run log, best policies,
checkpoint). One job at a time, in the order given; their results come back, in that order, to the loop's thread,
which alone changes the scheduler and publishes.

Why the engine needs no lock: breeding starts only when nothing is out but the survivors' re-evaluations (no held-out
evaluation, no record being stored), and every reply waits for it to end, so nothing else changes the engine meanwhile;
the loop reads only the members of P those leases carry, which breeding reads and does not write
(:meth:`~amfea_ros.core.AMFEA.ask_known`); a record's files read the population, which only the tell completing a
generation changes, and that tell (every tell, while a checkpoint is written) waits for the store (:mod:`.flow`). Most
of both is numpy and file writing, which let the loop's thread run between their steps. """

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor


class Background:
    """Jobs on one thread of their own, their results taken back in order (:meth:`done`).

    Args:
        wake: called (from that thread) as each job ends: the loop's thread wakes to take its result.
    """

    def __init__(self, wake: Callable[[], None] = lambda: None, name: str = "evolver-work") -> None:
        self._pool = ThreadPoolExecutor(1, thread_name_prefix=name)
        self._jobs: deque[tuple[object, Future]] = deque()
        self._wake = wake

    def submit(self, tag: object, fn: Callable, *args) -> None:
        """Run ``fn(*args)`` after the jobs already given; its result comes back with ``tag``."""
        future = self._pool.submit(fn, *args)
        future.add_done_callback(lambda _: self._wake())
        self._jobs.append((tag, future))

    @property
    def busy(self) -> bool:
        """Jobs given and not taken back."""
        return bool(self._jobs)

    def holds(self, tag: object) -> bool:
        """Whether a job of ``tag`` is given and not taken back yet."""
        return any(t == tag for t, _ in self._jobs)

    def done(self) -> list[tuple[object, object]]:
        """``(tag, result)`` of the jobs that ended, in the order given, up to the first still running; a job's
        exception is raised here, in the caller's thread."""
        out = []
        while self._jobs and self._jobs[0][1].done():
            tag, future = self._jobs.popleft()
            out.append((tag, future.result()))
        return out

    def close(self) -> None:
        """Wait for the job running (a stop must not checkpoint an engine half-way through breeding); drop the
        rest."""
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._jobs.clear()
