"""The evolver's generations in flight without ROS: breeding and a record's files on a thread of their own, leases
built and sent in slices, replies that would change what a record's files read waiting for them, and a whole run
through it the same as a run told directly."""

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import drive, quadratic_fitness

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace, algorithm
from amfea_ros.orchestration.background import Background
from amfea_ros.orchestration.flow import GenerationFlow
from amfea_ros.orchestration.jobs import RecordQueue
from amfea_ros.orchestration.scheduler import Scheduler
from amfea_ros.orchestration.timing import GenerationClock
from amfea_ros.settings import Settings, TransportSettings
from amfea_ros.transport.convert import to_field


def problem(generations=3):
    space = UnifiedSpace([(4, 6, 2), (4, 6, 6, 2)], shared_layers=1)
    rng = np.random.default_rng(0)
    targets = [rng.uniform(-0.4, 0.4, space.task_param_count(k)) for k in range(2)]
    return space, AMFEAConfig(pop_per_task=6, generations=generations), quadratic_fitness(targets)


class Folder:
    """A run folder's ``record`` and ``checkpoints`` (every second generation), held up by ``gate`` while set."""

    def __init__(self):
        self.settings = SimpleNamespace(run=SimpleNamespace(checkpoint_every=2))
        self.written, self.gate = [], threading.Event()
        self.gate.set()

    def checkpoints(self, engine, record):
        return record["generation"] % 2 == 0 or engine.done

    def record(self, engine, record):
        self.gate.wait(10)
        record["recorded_at"] = time.time()
        self.written.append(record["generation"])


@pytest.fixture
def gated_breeding(monkeypatch):
    """Breeding after the initial population held, its offspring made but not yet the engine's batch, until the
    returned event is set (on the flow's thread: the loop reads the engine meanwhile)."""
    gate = threading.Event()

    def make_offspring(*args, **kwargs):
        offspring = real(*args, **kwargs)
        assert gate.wait(10)
        return offspring

    real = algorithm.make_offspring
    monkeypatch.setattr(algorithm, "make_offspring", make_offspring)
    return gate


def flow_of(generations=3, reevaluate=False):
    space, cfg, fit = problem(generations)
    engine = AMFEA(space, cfg, seed=1, reevaluate=reevaluate)
    settings = Settings.from_flat(dict(tasks="reach-v3,push-v3", pop_per_task=6, generations=generations,
                                       held_out_episodes=0, held_out_every=0))
    sched = Scheduler(engine, TransportSettings(lease_size=4, individuals_per_worker=4), "run")
    sched.heartbeat("e0", "h", 1, workers=2)
    clock = GenerationClock()
    records, folder = RecordQueue(engine, settings, sched, clock), Folder()
    return SimpleNamespace(engine=engine, sched=sched, records=records, folder=folder, fit=fit,
                           flow=GenerationFlow(engine, sched, records, folder, clock, Background()), sent=[])


def reply(s, lease, rows=None):
    ids = [lease.individual_ids[r] for r in (rows if rows is not None else range(len(lease.individual_ids)))]
    fitness = [s.fit(s.engine, SimpleNamespace(individual_id=i, task=s.engine.skill_factor(i))) for i in ids]
    return SimpleNamespace(run_id="run", lease_id=lease.lease_id, evaluator_id=lease.evaluator_id,
                           generation=lease.generation, individual_ids=to_field(ids, np.uint64),
                           fitness=to_field(fitness, np.float64), success=to_field([0.0] * len(ids), np.float32),
                           steps=to_field([0] * len(ids), np.uint32), errors=[""] * len(ids))


def turn(s, announced):
    """A turn of the evolver's loop: the flow's step, every lease sent answered."""
    announced += s.flow.step(lambda e: True, lambda lease: ("msg", lease.lease_id),
                             lambda lease, msg: s.sent.append(msg) or True)
    for msg in s.flow.undeferred():
        taken = s.flow.accept(msg)
        assert taken is not None and taken[1] is None, taken
        for record in taken[0]:
            s.records.add(record)


def run_to_the_end(s, announced, answered, reevaluate=False):
    """Turns, every lease sent answered whole, until the run is done and settled; then the announced records
    against a direct run's."""
    deadline = time.monotonic() + 60
    while not (s.engine.done and s.flow.settled):
        assert time.monotonic() < deadline
        turn(s, announced)
        for _, lease_id in [m for m in s.sent if m[1] not in answered]:
            answered.add(lease_id)
            lease = s.sched.leases.get(lease_id)
            taken = s.flow.accept(reply(s, lease))
            if taken is None:  # it waits for a record's files or the breeding: given back once they are done
                continue
            records, problem_ = taken
            assert problem_ is None, problem_
            for record in records:
                s.records.add(record)
        time.sleep(0.001)
    space, cfg, fit = problem()
    direct = drive(AMFEA(space, cfg, seed=1, reevaluate=reevaluate), fit)
    strip = [{k: v for k, v in r.items() if k not in ("recorded_at", "wall_time", "transport_time")}
             for r in announced]
    assert strip == direct and s.folder.written == [0, 1, 2, 3] == [r["generation"] for r in announced]


def test_a_run_through_the_flow_equals_a_direct_run_and_each_record_is_stored_once_in_order():
    s = flow_of()
    run_to_the_end(s, [], set())


def survivors_out_while_breeding(s, announced, answered):
    """Turns until generation 0 is answered and generation 1's breeding is on the thread; its leases then."""
    deadline = time.monotonic() + 30
    while True:
        assert time.monotonic() < deadline
        turn(s, announced)
        if s.engine.population is not None and s.flow.background.holds("breed"):
            return list(s.sched.leases.values())
        for lease in list(s.sched.leases.values()):
            answered.add(lease.lease_id)
            for record in s.flow.accept(reply(s, lease))[0]:
                s.records.add(record)
        time.sleep(0.001)


def test_the_survivors_re_evaluations_go_out_while_the_children_are_bred_and_their_replies_wait(gated_breeding):
    """With survivors re-evaluated, generation 1's members of P are leased as soon as generation 0 is complete,
    while its children are still being bred; a reply to them waits for the breeding and is taken once it ends,
    and the run is the direct run's."""
    s, announced, answered = flow_of(reevaluate=True), [], set()
    out = survivors_out_while_breeding(s, announced, answered)
    leased = [i for le in out for i in le.individual_ids]
    known = leased + list(s.sched.unleased)  # what the host's room allows out, the rest queued
    assert s.engine.batch is None and len(leased) == 8  # nothing bred; 2 workers' room of 4 each
    assert len(set(known)) == 12 and all(s.engine.pending(i) for i in known)  # P's 12 members again
    assert sorted(s.engine.skill_factor(i) for i in known) == sorted(s.engine.population.skill.tolist())
    first = out[0]
    answered.add(first.lease_id)
    assert s.flow.accept(reply(s, first)) is None and list(s.flow.deferred) and not s.flow.undeferred()
    gated_breeding.set()
    deadline = time.monotonic() + 30
    while s.flow.deferred:  # the breeding ends, and the reply that waited is taken
        assert time.monotonic() < deadline
        time.sleep(0.001)
        turn(s, announced)
    assert first.lease_id not in s.sched.leases and not any(s.engine.pending(i) for i in first.individual_ids)
    assert s.engine.batch.told.sum() == len(first.individual_ids)
    run_to_the_end(s, announced, answered, reevaluate=True)


def test_survivors_leased_before_the_breeding_and_taken_back_are_leased_once_more(gated_breeding):
    """A host that restarts while the survivors it holds wait for the breeding: they go back to the queue, pending,
    the bred batch adds none of them twice, and the run is the direct run's."""
    s, announced, answered = flow_of(reevaluate=True), [], set()
    out = survivors_out_while_breeding(s, announced, answered)
    answered.update(le.lease_id for le in out)  # the restarted host never answers them
    s.sched.heartbeat("e0", "h", 2, workers=2)  # the same id from another process
    assert not s.sched.leases and len(s.sched.unleased) == 12 and all(s.engine.pending(i) for i in s.sched.unleased)
    gated_breeding.set()
    deadline = time.monotonic() + 30
    while s.flow.background.holds("breed"):
        assert time.monotonic() < deadline
        time.sleep(0.001)
        turn(s, announced)
    queued = list(s.sched.unleased) + [i for le in s.sched.leases.values() for i in le.individual_ids]
    assert len(queued) == len(set(queued)) == 24  # the 12 children and P's 12, each once
    run_to_the_end(s, announced, answered, reevaluate=True)


def test_breeding_waits_for_nothing_out_and_a_completing_reply_waits_for_the_records_files():
    s, announced = flow_of(), []
    s.folder.gate.clear()  # the first record's files take their time
    turn(s, announced)  # nothing out: generation 0 is bred on the thread, nothing leased meanwhile
    assert s.flow.background.holds("breed") and not s.sched.leases
    records, deadline = [], time.monotonic() + 30
    while not records:  # generation 0 leased, sent and answered
        assert time.monotonic() < deadline
        time.sleep(0.001)
        turn(s, announced)
        for lease in list(s.sched.leases.values()):
            records += s.flow.accept(reply(s, lease))[0]
    s.records.add(records[0])
    while not s.flow.storing:  # generation 1 bred and leased; then generation 0's record goes to the thread
        assert time.monotonic() < deadline
        time.sleep(0.001)
        turn(s, announced)
    assert s.sched.leases and s.folder.written == [] and not announced
    first = next(iter(s.sched.leases.values()))  # generation 0 checkpoints: every reply waits for its files
    assert s.flow.accept(reply(s, first)) is None and list(s.flow.deferred)
    s.folder.gate.set()
    while not announced:
        assert time.monotonic() < deadline
        time.sleep(0.01)
        turn(s, announced)
    assert [r["generation"] for r in announced] == [0] and s.folder.written == [0] and not s.flow.deferred
    assert first.lease_id not in s.sched.leases  # the reply that waited was taken


def test_a_stop_stores_the_records_the_thread_did_not():
    s = flow_of()
    s.folder.gate.clear()
    s.flow.storing.extend([{"generation": 4}, {"generation": 5}])
    s.flow.background.submit("store", s.folder.record, s.engine, s.flow.storing[0])
    s.flow.background.submit("store", s.folder.record, s.engine, s.flow.storing[1])
    threading.Timer(0.2, s.folder.gate.set).start()
    stored = s.flow.close()
    assert [r["generation"] for r in stored] == [4, 5] and sorted(s.folder.written) == [4, 5]
