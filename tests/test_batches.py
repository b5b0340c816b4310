"""A host's lease of a generation: one message of every task it holds, signed once, refused whole when tampered
with, answered as it goes, each individual exactly once, and what a host that dies mid-lease had not answered
leased again."""

from types import SimpleNamespace

import numpy as np
import pytest
from ros_helpers import Procs, read_json, require_ros, ros_env, wait_for

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace
from amfea_ros.orchestration import auth
from amfea_ros.orchestration.intake import LeaseIntake, lease_jobs
from amfea_ros.orchestration.leases import validate_lease
from amfea_ros.orchestration.scheduler import Scheduler
from amfea_ros.settings import Settings, TransportSettings
from amfea_ros.transport.convert import from_field, to_field

TASKS = ["reach-v3", "push-v3"]


def two_tasks(pop_per_task=3):
    """An engine of two tasks with networks of different widths (so a lease's groups differ in size)."""
    space = UnifiedSpace([(39, 8, 4), (39, 6, 6, 4)], shared_layers=1)
    engine = AMFEA(space, AMFEAConfig(pop_per_task=pop_per_task, generations=2), seed=5, task_names=TASKS)
    settings = Settings.from_flat(dict(tasks=",".join(TASKS), pop_per_task=pop_per_task, steps=10, episodes=2,
                                       goals="random", hidden_layers="8"))
    return engine, settings


def reply_to(engine, lease, rows=None):
    """A FitnessBatch of ``rows`` of the lease (all by default), a made-up fitness of each individual's own genes."""
    ids = [lease.individual_ids[r] for r in (rows if rows is not None else range(len(lease.individual_ids)))]
    fitness = [float(engine.genotype(i).sum()) for i in ids]
    return SimpleNamespace(run_id="run#1", lease_id=lease.lease_id, evaluator_id=lease.evaluator_id,
                           generation=lease.generation, individual_ids=to_field(ids, np.uint64),
                           fitness=to_field(fitness, np.float64), success=to_field([0.0] * len(ids), np.float32),
                           steps=to_field([10] * len(ids), np.uint32), errors=[""] * len(ids), seconds=0.1)


def test_a_hosts_share_of_a_generation_is_one_message_signed_once_and_refused_whole_when_tampered_with():
    require_ros()
    from amfea_ros.transport.messages import genotype_batch, import_messages

    msg_types, _ = import_messages()
    engine, settings = two_tasks()
    sched = Scheduler(engine, TransportSettings(), "run#1")
    sched.heartbeat("host", "h", 1, workers=8)
    sched.refill()
    [lease] = sched.assign()  # the whole generation (6 individuals of 2 tasks): one lease
    assert sorted(lease.individual_ids) == list(range(6))
    key = auth.new_key()
    msg = auth.sign(genotype_batch(msg_types, lease, engine, settings, "run#1", [1, 2]), key)
    assert list(msg.tasks) == TASKS and list(msg.group_sizes) == [3, 3] and list(msg.layers) == [3, 4]
    assert validate_lease(msg, 10**6) is None and auth.verify(msg, key)
    params = from_field(msg.parameters, np.float32)
    np.testing.assert_array_equal(params, np.concatenate([engine.decode(i) for i in lease.individual_ids]))
    jobs = lease_jobs(msg, fast=True)  # each individual with its own task, network and parameters
    assert [j.job.task_name for j in jobs] == ["reach-v3"] * 3 + ["push-v3"] * 3
    assert [j.job.architecture for j in jobs] == [(39, 8, 4)] * 3 + [(39, 6, 6, 4)] * 3
    for job, individual in zip(jobs, lease.individual_ids):
        assert job.job.key == individual
        np.testing.assert_array_equal(job.job.params, engine.decode(individual))
    assert LeaseIntake("host", 4, 10**6, workers=8).offer(msg) is None
    for field, tamper in (("parameters", lambda m: m.parameters.__setitem__(len(m.parameters) - 1, 1.5)),
                          ("group_sizes", lambda m: setattr(m, "group_sizes", to_field([4, 2], np.uint32))),
                          ("tasks", lambda m: setattr(m, "tasks", TASKS[::-1])),
                          ("individual_ids", lambda m: m.individual_ids.__setitem__(0, 99))):
        copy = genotype_batch(msg_types, lease, engine, settings, "run#1", [1, 2])
        auth.sign(copy, key)
        tamper(copy)
        assert not auth.verify(copy, key), field  # the evaluator checks the MAC before anything: refused whole


def test_a_host_that_dies_mid_lease_has_only_what_it_did_not_answer_leased_again_each_individual_told_once():
    engine, _ = two_tasks(pop_per_task=4)
    now = [0.0]
    sched = Scheduler(engine, TransportSettings(evaluator_timeout_s=5.0), "run#1", clock=lambda: now[0])
    sched.heartbeat("dying", "h", 1, workers=3)
    sched.heartbeat("steady", "h", 2, workers=1)
    sched.refill()
    leases = sched.assign()
    [dying] = [le for le in leases if le.evaluator_id == "dying"]  # its share in one lease: 6 of the 8
    steady = [le for le in leases if le.evaluator_id == "steady"]
    assert len(dying.individual_ids) == 6 and sum(len(le.individual_ids) for le in steady) == 2
    assert sched.accept(reply_to(engine, dying, rows=[0, 2]))[1] is None  # answered as it goes, then it dies
    answered = {dying.individual_ids[0], dying.individual_ids[2]}
    for lease in steady:
        assert sched.accept(reply_to(engine, lease))[1] is None
    now[0] = 6.0
    sched.heartbeat("steady", "h", 2, workers=1)
    sched.expire()
    assert "dying" not in sched.evaluators and sched.counters.reassigned == 4
    assert sorted(sched.unleased) == sorted(set(dying.individual_ids) - answered)
    late = reply_to(engine, dying, rows=[1])
    assert sched.accept(late)[1][0] == "unknown_lease"  # a late answer of the dead host's changes nothing
    records = []
    while not records:
        for lease in sched.assign():
            assert lease.evaluator_id == "steady" and not set(lease.individual_ids) & answered
            got, problem = sched.accept(reply_to(engine, lease))
            assert problem is None, problem
            records += got
    assert sched.counters.accepted == 8 and sched.counters.by_evaluator == {"dying": 2, "steady": 6}
    told = AMFEA(engine.space, engine.config, seed=5, task_names=TASKS)  # the same generation told directly
    ids = [r.individual_id for r in told.ask()]
    direct = told.tell(ids, [float(told.genotype(i).sum()) for i in ids], [0.0] * len(ids), [10] * len(ids))
    assert records == direct


def test_an_evaluator_answers_a_lease_of_two_tasks_once_per_individual_and_refuses_a_tampered_one_whole(tmp_path):
    require_ros()
    procs = Procs(ros_env(111, tmp_path), tmp_path / "logs")
    out = tmp_path / "batch.json"
    try:
        procs.node("host", "evaluator", evaluator_id="host", workers=2, simulated_episode_s=0.01)
        probe = procs.start("probe", ["tests/ros_probe.py", "batch", "host", str(out), "120"])
        assert probe.wait(timeout=150) == 0, procs.log("probe")
        wait_for(lambda: out.exists(), 10, "the probe's record", procs)
    finally:
        procs.stop_all()
    got = read_json(out)
    replies = [r for r in got["replies"] if r["lease_id"] == 1]
    ids = [i for r in replies for i in r["ids"]]
    assert sorted(ids) == [11, 12, 13, 20, 21], got["replies"]  # every individual of the lease, each once
    assert all(r["verified"] for r in replies) and not [r for r in got["replies"] if r["lease_id"] == 2]
    for reply in replies:  # each individual evaluated with its own parameters, cut from the one flat array
        for individual, fitness in zip(reply["ids"], reply["fitness"]):
            assert fitness == pytest.approx(-got["parameters"]["1"][str(individual)], rel=1e-6)
    diag = got["diagnostics"]
    assert int(diag["rejected.bad_mac"]) == 1 and int(diag["leases"]) == 1, diag
    assert "rejected (bad_mac" in procs.log("host")


def test_heartbeats_that_waited_unread_in_the_evolver_keep_their_host_and_count_from_their_arrival(tmp_path):
    require_ros()
    procs = Procs(ros_env(137, tmp_path), tmp_path / "logs")
    out = tmp_path / "backlog.json"
    try:
        probe = procs.start("probe", ["tests/ros_probe.py", "backlog", str(out), "60"])
        assert probe.wait(timeout=90) == 0, procs.log("probe")
    finally:
        procs.stop_all()
    got = read_json(out)
    assert got["joined"], got
    # 2.6 s unread at a 1 s timeout: by the reading alone the host is silent (the control) ...
    assert got["silent_as_read"] == ["e0"], got
    # ... but its heartbeats of those 2 s are taken before any silence is counted, each from its arrival: the last
    # about 0.6 s before it was read (counted from its reading, it would read 0), the first about 2.6 s
    assert got["taken"] >= 20 and got["kept"], got
    assert 0.4 < got["heard_s_ago"] < 1.0, got
    assert 2.2 < got["lag_max"] < 3.5, got


def test_a_heartbeats_arrival_is_read_from_its_message_info_on_the_schedulers_clock_or_not_at_all():
    import time

    from amfea_ros.nodes.evaluator_links import IMPLAUSIBLE_WAIT_S, EvaluatorLinks

    logged = []
    links = EvaluatorLinks.__new__(EvaluatorLinks)  # only what received() reads: the scheduler's clock, the logger
    links.scheduler = SimpleNamespace(clock=lambda: 100.0)
    links.node = SimpleNamespace(get_logger=lambda: SimpleNamespace(warning=logged.append))
    links.told_clock = False
    now = time.time_ns()
    assert links.received(None) is None and links.received({}) is None
    assert links.received({"received_timestamp": 0}) is None  # DDS gave no time: read as it is read
    assert links.received({"received_timestamp": now - 2_000_000_000}) == pytest.approx(98.0, abs=0.2)
    assert links.received({"received_timestamp": now + 5_000_000_000}) == 100.0  # a clock stepped back: no wait
    stamp = now - int((IMPLAUSIBLE_WAIT_S + 60) * 1e9)  # on some other clock: not believed, said once
    assert links.received({"received_timestamp": stamp}) is None
    assert links.received({"received_timestamp": stamp}) is None
    assert len(logged) == 1 and "not this process's system clock" in logged[0]


def test_the_evolver_takes_the_waiting_heartbeats_before_it_counts_silences():
    from amfea_ros.nodes.evaluator_links import EvaluatorLinks
    from amfea_ros.nodes.evolver import EvolverNode

    calls = []
    links = SimpleNamespace(take_heartbeats=lambda: calls.append("take"),
                            scheduler=SimpleNamespace(turn=lambda: calls.append("turn")))
    EvaluatorLinks.turn(links)
    assert calls == ["take", "turn"]
    node = SimpleNamespace(
        finished=False, done_at=None, claim=SimpleNamespace(rival=lambda: None),
        records=SimpleNamespace(poll=lambda: None, evaluating=False), engine=SimpleNamespace(done=False),
        flow=SimpleNamespace(settled=False, step=lambda *a: [], undeferred=lambda: []),
        links=SimpleNamespace(turn=lambda: calls.append("links.turn"), upkeep=lambda *a: None, ready=None,
                              build=lambda *a, **k: None, publish=None),
        scheduler=SimpleNamespace(turn=lambda: calls.append("scheduler.turn alone")),
        state=SimpleNamespace(rmp_image=SimpleNamespace(poll=lambda: None)),
        settings=SimpleNamespace(transport=SimpleNamespace(no_evaluator_warning_s=30.0)), run_id="r")
    EvolverNode.step(node)  # the evolver's turn is the links' (heartbeats first), not the scheduler's alone
    assert calls[2:] == ["links.turn"]
