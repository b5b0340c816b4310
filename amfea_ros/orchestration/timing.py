"""The clocks behind a run's timing fields (:data:`amfea_ros.runlog.TIMING_KEYS`): what the run directory and the
evolver node measure of a run, and what ``benchmarks/run_profile.py`` splits a run's wall time by.

- :class:`Stopwatch`: seconds spent in timed sections (the run directory's writing, the evolver's transport);
- :class:`GenerationClock`: the evolver's clocks of the generation in progress, as the runner measures its own;
- :func:`process_started_at`: when this process started, by the kernel's clock (a run's start-up begins there);
- :class:`Gaps`: the intervals between successive events of each source (an evaluator's heartbeats as they are
  read, the turns of a node's loop), for the liveness figures of a fleet (``benchmarks/fleet.py``).

Nothing here changes what a run computes: every field it fills is a timing, left out where runs are compared.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np


class Stopwatch:
    """Seconds spent in timed sections, ``with watch: ...`` (one at a time in each thread; threads' sections add
    up): ``last`` the latest section's, ``total`` every section's, and :meth:`take` those since the previous take."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.last = self.total = 0.0
        self._untaken = 0.0
        self._since = threading.local()
        self._lock = threading.Lock()

    def __enter__(self) -> Stopwatch:
        self._since.at = self.clock()
        return self

    def __exit__(self, *exc) -> None:
        last = self.clock() - self._since.at
        with self._lock:
            self.last = last
            self.total += last
            self._untaken += last

    def take(self) -> float:
        """The seconds timed since the previous take (or since the start)."""
        with self._lock:
            seconds, self._untaken = self._untaken, 0.0
        return seconds


class GenerationClock:
    """The evolver's clocks, into each generation's record with the runner's meaning:

    - ``train_time``: the generation's ask (its offspring built) and the tell that completed it;
    - ``eval_time``: from the ask's end to the generation's completion, that tell aside; where work of the
      generation is out before its ask ends (the survivors' re-evaluations, :meth:`begin`), from that work's start,
      so that the ask overlaps it;
    - ``evaluator_wait_time``: from that start to its first lease out (no evaluator ready to take one: the start
      of a run waits here for its evaluators);
    - at logging, ``wall_time`` (since the run's loop started) and ``transport_time`` (:attr:`transport`: leases
      built, signed and sent, results' MACs checked, for the generation and the evaluations after it).
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.ask, self.tell, self.transport = Stopwatch(clock), Stopwatch(clock), Stopwatch(clock)
        self.loop_started = self.started = clock()
        self.first_out: float | None = None
        self._begun = False  # the generation's evaluation started before its ask ended

    def begin(self) -> None:
        """Work of the next generation is ready before its ask (its survivors' re-evaluations): its evaluation, and
        its wait for an evaluator, start now rather than at the ask's end. Called before that ask starts."""
        self.started, self.first_out, self._begun = self.clock(), None, True

    @contextmanager
    def asking(self) -> Iterator[None]:
        """Times the generation's ask; its evaluation starts when the ask ends, unless it began before."""
        with self.ask:
            yield
        if not self._begun:
            self.started, self.first_out = self.clock(), None
        self._begun = False

    def asked(self, engine) -> list:
        """``engine.ask()`` (the next offspring built, on whatever thread), timed as the generation's ask."""
        with self.asking():
            return engine.ask()

    def work_out(self) -> None:
        """A lease went out (the generation's first one ends its wait for an evaluator)."""
        if self.first_out is None:
            self.first_out = self.clock()

    def completed(self) -> dict[str, float]:
        """The timings of the generation that the last tell completed."""
        waited = 0.0 if self.first_out is None else self.first_out - self.started
        return {"train_time": self.ask.last + self.tell.last,
                "eval_time": self.clock() - self.started - self.tell.last, "evaluator_wait_time": waited}

    def logged(self) -> dict[str, float]:
        """The timings of a record as it goes into the log."""
        return {"wall_time": self.clock() - self.loop_started, "transport_time": self.transport.take()}


def process_started_at(pid: int | str = "self") -> float | None:
    """When process ``pid`` started, in seconds since the epoch, by the kernel's clock (``/proc``, to its tick: 10 ms
    mostly); None where ``/proc`` does not say."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()  # the command name, in brackets, may hold spaces
        after_boot = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22 of proc_pid_stat(5): the start, after boot
        return time.time() - (time.clock_gettime(time.CLOCK_BOOTTIME) - after_boot)
    except (OSError, ValueError, IndexError, AttributeError):
        return None


class Gaps:
    """The intervals between successive events of each source: :meth:`event` at each one, :meth:`summary` of the
    latest ``keep`` intervals (all sources together) and the largest of all, with its source."""

    def __init__(self, keep: int = 100_000) -> None:
        self.last: dict[str, float] = {}
        self.intervals: deque[float] = deque(maxlen=keep)
        self.events = 0
        self.largest, self.largest_source = 0.0, ""

    def event(self, source: str, now: float) -> float:
        """An event of ``source`` at ``now``; returns the interval since its previous one (0 for its first)."""
        self.events += 1
        before = self.last.get(source)
        self.last[source] = now
        if before is None:
            return 0.0
        gap = now - before
        self.intervals.append(gap)
        if gap > self.largest:
            self.largest, self.largest_source = gap, source
        return gap

    def forget(self, source: str) -> None:
        """``source`` is gone: its next event starts afresh (a rejoin is no gap)."""
        self.last.pop(source, None)

    def summary(self) -> dict:
        """``events``, ``sources``, the intervals' median and 99th percentile, ``max`` and ``max_source``."""
        gaps = np.asarray(self.intervals) if self.intervals else np.zeros(1)
        return {"events": self.events, "sources": len(self.last), "p50": float(np.percentile(gaps, 50)),
                "p99": float(np.percentile(gaps, 99)), "max": self.largest, "max_source": self.largest_source}
