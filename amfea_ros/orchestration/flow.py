"""The evolver's generations in flight, without ROS: what its loop does each turn between reading messages, its
long single steps on a thread of their own (:class:`~.background.Background`) and the rest in slices, so that the
loop goes on reading heartbeats and replies throughout.

- Once nothing is out, the next generation's offspring are bred on that thread (the engine's ask: its order
  allows nothing earlier, since selection and the RMP update need every result of the generation before). The
  survivors' re-evaluations, which breeding does not make (``engine.ask_known()``), are queued first and leased
  while it breeds; their replies wait for the breeding to end.
- Its individuals are leased (:meth:`~.scheduler.Scheduler.assign`: a host's share in one lease) and each lease's
  message is built, signed and published by the loop, as many a turn as ``slice_s`` allows (on the loop's thread:
  a build is numpy and hashing that would otherwise contend with the loop for the interpreter).
- A complete record (:class:`~.jobs.RecordQueue`) is stored into the run folder (run log, best policies,
  checkpoint) on the thread once the next generation's offspring are bred, so that the hosts work while it is
  written; the loop announces it (topics, log) when it is stored. A reply that would complete a generation while a
  record is being stored waits for the store to end: it would change the population the record's files are read
  from; while the store writes a checkpoint, every reply waits (a tell between two of its arrays would tear it).
  Breeding and storing never overlap: breeding starts only once a generation is complete, and a store is given only
  after the breeding.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from ..core import AMFEA
from .background import Background
from .jobs import RecordQueue
from .scheduler import Scheduler
from .timing import GenerationClock

BREED, STORE = "breed", "store"
"""Tags of the thread's jobs: the next offspring, a record's storing."""
SLICE_S = 0.05
"""How long a turn of the loop builds and sends leases before it reads again."""


class GenerationFlow:
    """See the module docstring.

    Args:
        engine, scheduler, records, rundir, clock: the evolver's (``rundir.record(engine, record)`` stores one).
        background: the thread of breeding and of the records' files.
        slice_s: how long a turn builds and sends leases.
    """

    def __init__(self, engine: AMFEA, scheduler: Scheduler, records: RecordQueue, rundir, clock: GenerationClock,
                 background: Background, slice_s: float = SLICE_S) -> None:
        self.engine, self.scheduler, self.records, self.rundir = engine, scheduler, records, rundir
        self.clock, self.background, self.slice_s = clock, background, slice_s
        self.outbox: deque = deque()  # leases given out whose messages are not sent yet
        self.storing: deque[dict] = deque()  # records given to the thread, in order
        self.deferred: deque = deque()  # replies that wait for a record's store

    @property
    def settled(self) -> bool:
        """Nothing on the thread or in the outbox and no complete record waiting (a run may end)."""
        return not self.background.busy and not self.outbox and self.records.ready is None

    def step(self, ready: Callable[[str], bool], build: Callable, publish: Callable) -> list[dict]:
        """A turn: what the thread finished taken back (offspring queued, records stored), the next offspring asked
        for when nothing is out, new leases given out and as many of their messages as a slice allows built
        (``build(lease)``) and sent (``publish(lease, msg)``, in order), and a complete record given to the thread
        once no breeding is in flight; returns the records stored since the last turn (to announce)."""
        sched, stored = self.scheduler, []
        for tag, result in self.background.done():
            if tag == BREED:
                sched.queue(result)
            else:
                stored.append(self.storing.popleft())
        breeding = self.background.holds(BREED)
        if sched.idle and not breeding and not self.records.evaluating and not self.engine.done:
            known = self.engine.ask_known()  # the survivors' re-evaluations: out while the children are bred
            if known:
                sched.queue(known)
                self.clock.begin()
            self.background.submit(BREED, self.clock.asked, self.engine)
            breeding = True
            if not sched.unleased:
                return stored
        self.outbox.extend(sched.assign(ready))
        end = time.perf_counter() + self.slice_s
        while self.outbox and time.perf_counter() < end:
            lease = self.outbox.popleft()
            if lease.lease_id in sched.leases and publish(lease, build(lease)):  # (not taken back meanwhile)
                self.clock.work_out()
        record = None if breeding else self.records.take()
        if record is not None:  # after its successor's offspring: a checkpoint holds them whole
            self.storing.append(record)
            self.background.submit(STORE, self.rundir.record, self.engine, record)
        return stored

    def accept(self, msg) -> tuple[list[dict], tuple[str, str] | None] | None:
        """A (MAC-checked) reply taken (:meth:`~.scheduler.Scheduler.accept`, timed as the tell), or None: one that
        would complete the generation waits while a record is stored, and every one while the next offspring are
        bred (the thread is making the batch it would be told into); :meth:`undeferred` gives them back."""
        if self.waits(msg):
            self.deferred.append(msg)
            return None
        with self.clock.tell:
            return self.scheduler.accept(msg)  # selection and RMP update when a generation completes

    @property
    def checkpointing(self) -> bool:
        """Whether a record being stored brings a checkpoint with it (``checkpoint_every``, the run's end)."""
        return any(self.rundir.checkpoints(self.engine, record) for record in self.storing)

    def waits(self, msg) -> bool:
        """Whether a reply must wait: while the next offspring are bred, and, while a record is stored, one that
        would complete the generation or meet a checkpoint being written."""
        return self.background.holds(BREED) or bool(self.storing) and (self.checkpointing or
                                                                       self.scheduler.completes(msg))

    def undeferred(self) -> list:
        """The replies that waited and need not wait any longer (:meth:`waits`)."""
        out, wait = [], deque()
        for msg in self.deferred:
            (wait if self.waits(msg) else out).append(msg)
        self.deferred = wait
        return out

    def close(self) -> list[dict]:
        """On a stop: the thread's running job finished, the others dropped; the records given to it that it did
        not store are stored now (each is written once: a stored record says when, ``recorded_at``). Returns every
        record stored since the last turn."""
        self.background.close()
        self.outbox.clear()
        stored = list(self.storing)
        for record in stored:
            if "recorded_at" not in record:
                self.rundir.record(self.engine, record)
        self.storing.clear()
        return stored
