"""The lease scheduler without ROS: leases, heartbeats, reassignment, exactly-once acceptance (a fake clock)."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import drive, quadratic_fitness

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace
from amfea_ros.orchestration.scheduler import Scheduler
from amfea_ros.settings import TransportSettings
from amfea_ros.transport.convert import to_field


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def problem_setup(generations=3):
    space = UnifiedSpace([(4, 6, 2), (4, 6, 6, 2)], shared_layers=1)
    rng = np.random.default_rng(0)
    targets = [rng.uniform(-0.4, 0.4, space.task_param_count(k)) for k in range(2)]
    cfg = AMFEAConfig(pop_per_task=6, generations=generations)
    return space, cfg, quadratic_fitness(targets)


@pytest.fixture
def setup():
    space, cfg, fit = problem_setup()
    clock, logs = Clock(), []
    engine = AMFEA(space, cfg, seed=1)
    sched = Scheduler(engine, TransportSettings(lease_size=4, individuals_per_worker=2, evaluator_timeout_s=5.0,
                                                lease_timeout_s=60.0), "run", clock=clock,
                      log=lambda level, text: logs.append((level, text)))
    return SimpleNamespace(engine=engine, sched=sched, clock=clock, logs=logs, fit=fit, held=[])


def reply(s, lease, evaluator=None, **changes):
    engine = s.engine
    fitness = ([1.0] * len(lease.individual_ids) if "fitness" in changes else
               [s.fit(engine, SimpleNamespace(individual_id=i, task=engine.skill_factor(i)))
                for i in lease.individual_ids])
    msg = SimpleNamespace(run_id="run", lease_id=lease.lease_id, evaluator_id=evaluator or lease.evaluator_id,
                          generation=lease.generation, individual_ids=to_field(lease.individual_ids, np.uint64),
                          fitness=to_field(fitness, np.float64), success=to_field([0.0] * len(fitness), np.float32),
                          steps=to_field([0] * len(fitness), np.uint32), errors=[""] * len(fitness))
    for key, value in changes.items():
        setattr(msg, key, value)
    return msg


def test_a_host_gets_its_share_in_one_lease_of_task_groups_as_far_as_its_workers_can_take(setup):
    s = setup
    assert s.sched.heartbeat("e0", "h", 1) is None and s.sched.heartbeat("e1", "h", 2, workers=4) is None
    s.sched.refill()  # 12 individuals of 2 tasks
    leases = s.sched.assign()
    by_host = {ev: [le for le in leases if le.evaluator_id == ev] for ev in ("e0", "e1")}
    # e1 (4 of the 5 workers) may hold 8 (2 a worker) of its share of 10: two leases of lease_size 4; e0 2 of its 3
    assert [len(le.individual_ids) for le in by_host["e1"]] == [4, 4]
    assert [len(le.individual_ids) for le in by_host["e0"]] == [2]
    for lease in leases:  # grouped by task, each task's individuals in queue order
        tasks = [s.engine.skill_factor(i) for i in lease.individual_ids]
        assert tasks == sorted(tasks)
        assert [i for i in lease.individual_ids] == sorted(lease.individual_ids, key=s.engine.skill_factor)
    out = [i for le in leases for i in le.individual_ids]
    assert len(out) == len(set(out)) == 10 and len(s.sched.unleased) == 2
    assert s.sched.assign() == []  # nothing more until something comes back
    first = by_host["e1"][0]
    assert s.sched.accept(reply(s, first))[1] is None
    [more] = s.sched.assign()  # room for a worker's worth again: the queue's last two
    assert more.evaluator_id == "e1" and len(more.individual_ids) == 2 and not s.sched.unleased


def test_a_reply_may_answer_part_of_a_lease_and_every_individual_is_told_once(setup):
    s = setup
    s.sched.heartbeat("e0", "h", 1, workers=6)
    s.sched.refill()
    leases = s.sched.assign()
    assert [len(le.individual_ids) for le in leases] == [4, 4, 4]  # its whole share, in leases of lease_size
    lease = leases[0]
    first, rest = lease.individual_ids[:1], lease.individual_ids[1:]
    part = reply(s, lease)
    part.individual_ids, part.fitness = part.individual_ids[:1], part.fitness[:1]
    part.success, part.steps, part.errors = part.success[:1], part.steps[:1], part.errors[:1]
    assert s.sched.accept(part) == ([], None) and lease.told == set(first)
    assert s.sched.accept(part)[1][0] == "duplicate"  # answered already: changes nothing
    assert lease.lease_id in s.sched.leases and s.sched.counters.accepted == 1
    whole = reply(s, lease)
    assert s.sched.accept(whole)[1][0] == "duplicate"  # names the one answered
    for key in ("individual_ids", "fitness", "success", "steps", "errors"):
        setattr(whole, key, getattr(whole, key)[1:])
    assert s.sched.accept(whole)[1] is None
    assert lease.lease_id not in s.sched.leases and s.sched.counters.accepted == 4
    assert s.sched.accept(whole)[1][0] == "duplicate" and set(rest) <= lease.told


def test_a_reply_is_accepted_exactly_once_and_hostile_replies_change_nothing(setup):
    s = setup
    s.sched.heartbeat("e0", "h", 1)
    s.sched.heartbeat("e1", "h", 2)
    s.sched.refill()
    lease = s.sched.assign()[0]
    for bad, reason in ((dict(run_id="other"), "foreign_run"), (dict(lease_id=999), "unknown_lease"),
                        (dict(evaluator_id="e1"), "wrong_evaluator"), (dict(evaluator_id="mallory"),
                                                                       "unknown_evaluator"),
                        (dict(generation=7), "stale_generation"),
                        (dict(fitness=to_field([np.nan] * len(lease.individual_ids), np.float64)), "non_finite")):
        records, problem = s.sched.accept(reply(s, lease, **bad))
        assert records == [] and problem[0] == reason
    assert lease.lease_id in s.sched.leases and s.sched.counters.accepted == 0
    records, problem = s.sched.accept(reply(s, lease))
    assert problem is None and s.sched.counters.accepted == len(lease.individual_ids)
    _, problem = s.sched.accept(reply(s, lease))
    assert problem[0] == "duplicate"
    assert s.sched.counters.accepted == len(lease.individual_ids)


def run_to_end(s, dead_after: dict[str, int] | None = None):
    """Pump the scheduler as the evolver node does; live evaluators answer every lease and beat every second. An
    evaluator in ``dead_after`` stops answering and beating after that step (its leases stay out)."""
    records, step, dead_after = [], 0, dead_after or {}
    alive = lambda ev: step <= dead_after.get(ev, 10**9)  # noqa: E731
    while not s.engine.done:
        step += 1
        s.sched.expire()
        if s.sched.idle:
            s.sched.refill()
        for lease in s.sched.assign():
            if alive(lease.evaluator_id):
                got, problem = s.sched.accept(reply(s, lease))
                assert problem is None, problem
                records += got
            else:
                s.held.append(lease)
        s.clock.t += 1.0
        for ev, process in s.sched.processes.items():
            if alive(ev):
                s.sched.heartbeat(ev, process.hostname, process.pid)
        assert step < 1000
    return records


def reference_records():
    space, cfg, fit = problem_setup()
    return drive(AMFEA(space, cfg, seed=1), fit)


def test_scheduled_run_equals_a_direct_run(setup):
    setup.sched.heartbeat("e0", "h", 1)
    assert run_to_end(setup) == reference_records()
    assert setup.sched.counters.accepted == 12 * 4 and setup.sched.counters.reassigned == 0


def test_silent_evaluator_loses_its_leases_and_the_run_completes_exactly_once(setup):
    s = setup
    s.sched.heartbeat("e0", "h", 1)
    s.sched.heartbeat("e1", "h", 2)
    records = run_to_end(s, {"e1": 1})
    assert records == reference_records()
    assert s.held and s.sched.counters.reassigned >= 1
    assert "e1" not in s.sched.evaluators
    assert any("vanished" in text for _, text in s.logs)
    assert sum(s.sched.counters.by_evaluator.values()) == 12 * 4  # every individual once
    late, problem = s.sched.accept(reply(s, s.held[0], fitness=to_field([1.0] * len(s.held[0].individual_ids),
                                                                         np.float64)))
    assert problem[0] in ("unknown_lease", "stale_generation", "unknown_evaluator") and late == []


def test_restarted_evaluator_gives_its_leases_back_at_once(setup):
    s = setup
    s.sched.heartbeat("e0", "h", 1)
    s.sched.refill()
    held = s.sched.assign()
    assert held and all(le.evaluator_id == "e0" for le in held)
    s.sched.heartbeat("e0", "h", 99)  # same id, new pid
    assert not s.sched.leases and s.sched.counters.reassigned == sum(len(le.individual_ids) for le in held)
    assert any("restarted" in text for _, text in s.logs)


def test_lease_timeout_requeues_and_new_settings_apply_at_once(setup):
    s = setup
    s.sched.heartbeat("e0", "h", 1)
    s.sched.refill()
    first = s.sched.assign()
    s.clock.t = 61.0
    s.sched.heartbeat("e0", "h", 1)
    s.sched.expire()
    assert not s.sched.leases and any("timed out" in text for _, text in s.logs)
    s.sched.settings = replace(s.sched.settings, lease_size=1, individuals_per_worker=3)
    again = s.sched.assign()
    assert len(again) == 3 and all(len(le.individual_ids) == 1 for le in again)
    requeued = {i for le in first for i in le.individual_ids}
    assert requeued == {le.individual_ids[0] for le in again[:len(requeued)]}  # requeued work goes out first


def test_lease_timeout_follows_the_work_however_long_an_evaluation_takes(setup):
    """An evaluator that keeps saying it works on one of our leases keeps all of its leases, for ten times the
    timeout and more; once it goes idle without answering one, that one times out after the timeout."""
    s = setup
    s.sched.settings = replace(s.sched.settings, lease_size=1)
    s.sched.heartbeat("e0", "h", 1)
    s.sched.refill()
    working, queued = s.sched.assign()  # two leases: one being evaluated, one waiting behind it
    for t in range(10, 700, 10):  # 690 s, the timeout is 60 s
        s.clock.t = float(t)
        s.sched.heartbeat("e0", "h", 1, working.lease_id)
        s.sched.expire()
    assert set(s.sched.leases) == {working.lease_id, queued.lease_id}
    s.sched.accept(reply(s, working))
    start = s.clock.t
    s.clock.t = start + 59.0
    s.sched.heartbeat("e0", "h", 1, 0)  # idle: it does not have the queued lease (lost, or refused)
    s.sched.expire()
    assert queued.lease_id in s.sched.leases
    s.clock.t = start + 61.0
    s.sched.heartbeat("e0", "h", 1, 0)
    s.sched.expire()
    assert not s.sched.leases and any("timed out" in text for _, text in s.logs)


def test_bad_heartbeat_is_refused(setup):
    assert setup.sched.heartbeat("", "h", 1)[0] == "bad_heartbeat"
    assert setup.sched.heartbeat("x" * 300, "h", 1)[0] == "bad_heartbeat"
    assert not setup.sched.evaluators


def test_held_out_evaluations_go_out_first_and_their_results_are_kept_apart(setup):
    from amfea_ros.envs.held_out import HeldOutJob

    s = setup
    s.sched.heartbeat("e0", "h", 1)
    run_to_end_of_generation_zero(s)
    jobs = [HeldOutJob.of(k, ("reach-v3", "push-v3"), k, 1, (39, 4), np.zeros(160), "tanh", 2) for k in range(2)]
    s.sched.queue_held_out(jobs)
    assert not s.sched.idle and not s.sched.held_out_done
    leases = s.sched.assign()
    assert [le.held_out for le in leases] == jobs and all(le.individual_ids == [le.held_out.key] for le in leases)
    s.clock.t += 100.0  # e0 goes silent: held-out work is reassigned like any other
    s.sched.expire()
    assert sorted(j.key for j in s.sched.held_out_queue) == [0, 1]
    s.sched.heartbeat("e1", "h", 2)
    leases = s.sched.assign()
    before = s.engine.evaluations_total
    for lease in leases:
        msg = SimpleNamespace(run_id="run", lease_id=lease.lease_id, evaluator_id="e1", generation=lease.generation,
                              individual_ids=to_field([lease.held_out.key], np.uint64),
                              fitness=to_field([7.0], np.float64), success=to_field([0.5], np.float32),
                              steps=to_field([1000], np.uint32), errors=[""], seconds=1.0)
        assert s.sched.accept(msg) == ([], None)
    assert s.sched.held_out_done and s.sched.idle
    assert {k: (r.success, r.mean_return, r.steps) for k, r in s.sched.held_out_results.items()} == {
        0: (0.5, 7.0, 1000), 1: (0.5, 7.0, 1000)}
    assert s.engine.evaluations_total == before  # nothing of it reached the engine


def run_to_end_of_generation_zero(s):
    s.sched.refill()
    while s.engine.population is None:
        for lease in s.sched.assign():
            s.sched.accept(reply(s, lease))


def test_a_stall_of_the_evolvers_own_loop_is_not_the_evaluators_silence(setup):
    s = setup
    assert s.sched.heartbeat("e0", "h", 1) is None
    s.sched.refill()
    [lease, *_] = s.sched.assign()
    s.clock.t = 30.0  # the evolver's loop was busy (breeding) or starved for 30 s: no heartbeat was read meanwhile
    s.sched.stalled(30.0)
    s.sched.expire()
    assert "e0" in s.sched.evaluators and lease.lease_id in s.sched.leases
    s.clock.t = 36.0  # then truly silent past evaluator_timeout_s (5 s): gone, its leases back in the queue
    s.sched.expire()
    assert "e0" not in s.sched.evaluators and lease.lease_id not in s.sched.leases


def test_a_heartbeat_read_late_counts_from_its_arrival_and_keeps_its_evaluator_and_leases(setup):
    s = setup
    assert s.sched.heartbeat("e0", "h", 1) is None
    s.sched.refill()
    [lease, *_] = s.sched.assign()
    # heartbeats at 2, 4 and 6 s sat unread in the evolver's queue (a burst of joins); read at 6.5 s, each counts
    # from its arrival, and the lease it names is active since then
    s.clock.t = 6.5
    for arrived in (2.0, 4.0, 6.0):
        assert s.sched.heartbeat("e0", "h", 1, lease_id=lease.lease_id, received=arrived) is None
    assert s.sched.evaluators["e0"] == 6.0 and lease.active_at == 6.0
    assert max(s.sched.read_lag) == s.sched.read_lag_max == pytest.approx(4.5)  # (the first waited 0)
    s.clock.t = 10.5  # 4.5 s after the last arrival, within evaluator_timeout_s (5 s)
    s.sched.expire()
    assert "e0" in s.sched.evaluators and lease.lease_id in s.sched.leases
    # an arrival never counts later than its reading, nor an older arrival over a newer one
    assert s.sched.heartbeat("e0", "h", 1, received=99.0) is None and s.sched.evaluators["e0"] == 10.5
    assert s.sched.heartbeat("e0", "h", 1, received=3.0) is None and s.sched.evaluators["e0"] == 10.5
    s.clock.t = 15.6  # truly silent past the timeout: gone
    s.sched.expire()
    assert "e0" not in s.sched.evaluators and lease.lease_id not in s.sched.leases


def test_a_departed_evaluators_heartbeat_older_than_the_timeout_does_not_bring_it_back(setup):
    s = setup
    s.clock.t = 20.0
    problem = s.sched.heartbeat("e0", "h", 1, received=14.0)  # arrived 6 s ago (timeout 5 s), read only now
    assert problem is not None and problem[0] == "stale_heartbeat" and "e0" not in s.sched.evaluators
    assert not any("joined" in text for _, text in s.logs)
    assert s.sched.heartbeat("e0", "h", 1, received=19.0) is None and s.sched.evaluators["e0"] == 19.0
    assert any("e0 joined" in text for _, text in s.logs)


def test_the_reply_that_would_complete_a_generation_is_known_before_it_is_taken(setup):
    s = setup
    s.sched.heartbeat("e0", "h", 1, workers=6)
    s.sched.refill()
    *early, last = s.sched.assign()  # the generation in three leases
    assert not s.sched.completes(reply(s, early[0]))
    for lease in early:
        assert s.sched.accept(reply(s, lease))[1] is None
    part = reply(s, last)
    part.individual_ids = part.individual_ids[:1]
    assert s.sched.completes(reply(s, last)) and not s.sched.completes(part)
    records, problem = s.sched.accept(reply(s, last))
    assert problem is None and [r["generation"] for r in records] == [0]


def test_hosts_starting_together_get_one_small_lease_each_first_then_leases_that_double_a_round_at_a_time():
    """Table II's 300 episodes: one individual covers a 100-worker host's first lease (2 episodes a worker); the rest
    of each host's share follows in leases of 2, 4, 8, ... individuals, every host served before any gets its next."""
    space, _, _ = problem_setup()
    engine = AMFEA(space, AMFEAConfig(pop_per_task=30), seed=1)  # 60 individuals
    sched = Scheduler(engine, TransportSettings(lease_size=8), "run", episodes=300)
    for host in ("a", "b", "c"):
        sched.heartbeat(host, "h", 1, workers=100)
    sched.refill()
    sent = [(le.evaluator_id, len(le.individual_ids)) for le in sched.assign()]
    assert sent == [(h, 1) for h in "abc"] + [(h, 2) for h in "abc"] + [(h, 4) for h in "abc"] \
        + [(h, 8) for h in "abc"] + [(h, 5) for h in "abc"]  # 20 each; lease_size 8 caps the doubling
    assert not sched.unleased
    uneven = Scheduler(AMFEA(space, AMFEAConfig(pop_per_task=30), seed=1), TransportSettings(), "run", episodes=300)
    for host, workers in (("a", 100), ("b", 100), ("c", 50)):
        uneven.heartbeat(host, "h", 1, workers=workers)
    uneven.refill()  # shares 24, 24 and 12 (in proportion to the workers); rounds go on while any host has more
    sent = [(le.evaluator_id, len(le.individual_ids)) for le in uneven.assign()]
    assert sent == [("a", 1), ("b", 1), ("c", 1), ("a", 2), ("b", 2), ("c", 2), ("a", 4), ("b", 4), ("c", 4),
                    ("a", 8), ("b", 8), ("c", 5), ("a", 9), ("b", 9)]
    alone = Scheduler(AMFEA(space, AMFEAConfig(pop_per_task=30), seed=1), TransportSettings(), "run", episodes=300)
    alone.heartbeat("a", "h", 1, workers=100)
    alone.refill()  # no other host waits: the small lease, then the rest at once
    assert [len(le.individual_ids) for le in alone.assign()] == [1, 59]
    one_episode = Scheduler(AMFEA(space, AMFEAConfig(pop_per_task=30), seed=1), TransportSettings(), "run")
    one_episode.heartbeat("a", "h", 1, workers=4)
    one_episode.refill()  # E = 1: 2 individuals a worker first
    assert [len(le.individual_ids) for le in one_episode.assign()] == [8, 52]
