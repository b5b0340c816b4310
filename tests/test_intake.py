"""An evaluator's side of a lease without ROS: what it refuses, the jobs a lease becomes, answers assembled in lease
order whoever ran them, and worker processes that survive a kill -9 of one of them mid-episode."""

import math
import os
import signal
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.envs.workers import LocalEvaluators, WorkerProcesses
from amfea_ros.orchestration.intake import LeaseIntake, lease_jobs
from amfea_ros.orchestration.leases import Lease
from amfea_ros.orchestration.scheduler import Scheduler
from amfea_ros.settings import Settings, TransportSettings
from amfea_ros.transport.messages import genotype_batch

TASK = "reach-v3"
MSG_TYPES = SimpleNamespace(GenotypeBatch=lambda: SimpleNamespace(held_out_protocol="", episode_seeds=[]))
"""GenotypeBatch stand-ins with the message's defaults for the fields a lease leaves unset (the intake reads fields
only)."""


def engine_and_settings(steps=25, goals="random", episodes=2):
    settings = Settings.from_flat(dict(tasks=TASK, pop_per_task=4, steps=steps, goals=goals, episodes=episodes,
                                       hidden_layers="8"))
    space = UnifiedSpace([(39, 8, 4)])
    engine = AMFEA(space, AMFEAConfig(pop_per_task=4), seed=3, task_names=[TASK])
    engine.ask()
    return engine, settings


def batch(engine, settings, lease_id=1, run_id="run#1", evaluator="e0", ids=(0, 1, 2, 3)):
    lease = Lease(lease_id, evaluator, list(ids), 0.0, generation=0)
    return genotype_batch(MSG_TYPES, lease, engine, settings, run_id, [11, 12])


def direct(engine, settings, ids):
    ev = TaskEvaluator(EvalSettings.of(settings))
    arch = tuple(engine.space.architectures[0])
    return [ev.evaluate(TASK, arch, engine.decode(i), [11, 12], individual=i).fitness for i in ids]


def test_a_lease_answers_in_its_order_whatever_order_its_jobs_finish_and_a_given_back_job_runs_again():
    engine, settings = engine_and_settings()
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6)
    assert intake.offer(batch(engine, settings)) is None and intake.busy
    jobs = [intake.next_job() for _ in range(4)]
    assert intake.next_job() is None and intake.current_lease == 1
    local = LocalEvaluators(fast=True)
    intake.give_back(jobs[1])  # its worker died: it is handed out again, first
    again = intake.next_job()
    assert again.ticket == jobs[1].ticket
    for job in [jobs[3], jobs[0], again, jobs[2]]:  # finishing out of order
        assert intake.completed() == []
        assert intake.record(job.ticket, local.run(job))
    assert not intake.record(jobs[2].ticket, local.run(jobs[2]))  # no lease in progress takes a second answer
    [(msg, rows, results, seconds)] = intake.completed()
    assert msg.lease_id == 1 and rows == [0, 1, 2, 3] and seconds >= 0 and not intake.busy
    assert [r.fitness for r in results] == direct(engine, settings, [0, 1, 2, 3])
    assert intake.offer(batch(engine, settings))[0] == "replayed"


def test_a_lease_is_answered_a_workers_worth_at_a_time_or_each_period_and_whole_at_its_end():
    engine, settings = engine_and_settings(goals="fixed", episodes=1)
    now = [0.0]

    def lease(lease_id):
        msg = batch(engine, settings, lease_id=lease_id)
        msg.episode_seeds = []  # fixed goals
        return msg

    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6, workers=2, clock=lambda: now[0])
    assert intake.offer(lease(1)) is None
    jobs, local = hand_out(intake), LocalEvaluators(fast=True)
    assert len(jobs) == 4
    results = {job.ticket: local.run(job) for job in jobs}
    rows = []
    for job in (jobs[2], jobs[0], jobs[3], jobs[1]):
        intake.record(job.ticket, results[job.ticket])
        now[0] += 0.1
        rows.append([answer.rows for answer in intake.answers(period_s=1.0)])
    # two workers: the second row done is a worker's worth (the evolver's room to lease the host more, while its
    # last two run); the third waits (one row, the period not passed); the fourth ends the lease with the rest
    assert rows == [[], [[0, 2]], [], [[1, 3]]] and not intake.busy
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6, workers=2, clock=lambda: now[0])
    assert intake.offer(lease(2)) is None
    jobs = hand_out(intake)
    intake.record(jobs[0].ticket, local.run(jobs[0]))
    assert intake.answers(period_s=1.0) == []
    now[0] += 1.5  # a period since the lease came: the one row done goes
    assert [a.rows for a in intake.answers(period_s=1.0)] == [[0]]
    for job in jobs[1:3]:
        intake.record(job.ticket, local.run(job))
    assert intake.completed() == []  # no partial replies from completed(), whatever the rows done
    # one worker holding 4: half of what it holds (2), then half of the 2 left (1), then the lease's end
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6, workers=1, clock=lambda: now[0])
    assert intake.offer(lease(3)) is None
    rows = []
    for job in hand_out(intake):
        intake.record(job.ticket, local.run(job))
        rows.append([answer.rows for answer in intake.answers(period_s=1.0)])
    assert rows == [[], [[0, 1]], [[2]], [[3]]]


def test_a_workers_worth_is_counted_over_all_the_leases_a_host_holds():
    """Two workers holding two leases of two: one row done of each is a worker's worth (half of the four held), so
    both are answered at once, each lease its own reply; a lease at a time, neither had it, and the evolver, seeing
    the host full, leased nothing more while its workers ran dry."""
    engine, settings = engine_and_settings(goals="fixed", episodes=1)
    now = [0.0]
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6, workers=2, clock=lambda: now[0])
    for lease_id, ids in ((1, (0, 1)), (2, (2, 3))):
        msg = batch(engine, settings, lease_id=lease_id, ids=ids)
        msg.episode_seeds = []
        assert intake.offer(msg) is None
    jobs, local = hand_out(intake), LocalEvaluators(fast=True)
    assert [job.ticket[1:3] for job in jobs] == [(1, 0), (1, 1), (2, 0), (2, 1)]
    intake.record(jobs[0].ticket, local.run(jobs[0]))
    assert intake.answers(period_s=1.0) == []  # one row of four: less than a worker's worth
    intake.record(jobs[2].ticket, local.run(jobs[2]))
    assert [(a.msg.lease_id, a.rows) for a in intake.answers(period_s=1.0)] == [(1, [0]), (2, [0])]
    assert intake.answers(period_s=1.0) == []
    for job in (jobs[1], jobs[3]):
        intake.record(job.ticket, local.run(job))
    assert [(a.msg.lease_id, a.rows) for a in intake.answers(period_s=1.0)] == [(1, [1]), (2, [1])]
    assert not intake.busy


def hand_out(intake) -> list:
    jobs = []
    while (job := intake.next_job()) is not None:
        jobs.append(job)
    return jobs


def episodes_of(job, episodes: int) -> list[tuple[int, int]]:
    """``(row, episode)`` of each episode a job runs."""
    first, count = job.job.episodes or (0, episodes)
    return [(job.ticket[2], e) for e in range(first, first + count)]


@pytest.mark.parametrize("goals", ["fixed", "random", "per_episode"])
def test_an_individuals_episodes_cut_in_chunks_across_workers_give_its_one_evaluation(goals):
    engine, settings = engine_and_settings(goals=goals, episodes=5)
    msg = batch(engine, settings)
    if goals != "fixed":
        msg.episode_seeds = [21, 22, 23, 24, 25]
    else:
        msg.episode_seeds = []
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6, workers=3)
    assert intake.offer(msg) is None
    jobs = hand_out(intake)
    # 20 episodes over 3 workers: the first two individuals whole (7 and 5 left per worker), then chunks of the
    # episodes left over the workers, down to one episode, each episode handed out once
    assert [j.job.episodes for j in jobs] == [None, None, (0, 4), (4, 1), (0, 2), (2, 1), (3, 1), (4, 1)]
    assert sorted(e for j in jobs for e in episodes_of(j, 5)) == [(r, e) for r in range(4) for e in range(5)]
    local = LocalEvaluators(fast=True)
    lost = jobs[4]  # (0, 2) of the last individual
    intake.give_back(lost)  # its worker died: its episodes go out again (cut as the episodes left say)
    again = hand_out(intake)
    assert sorted(e for j in again for e in episodes_of(j, 5)) == episodes_of(lost, 5)
    assert len(again) > 1 and again[0].ticket[3] == lost.ticket[3]  # re-cut, its first chunk starting where it did
    assert not intake.record(lost.ticket, local.run(lost))  # the old ticket names episodes no longer out
    jobs = [j for j in jobs if j is not lost] + again
    for job in reversed(jobs):  # chunks finishing in any order, on any worker
        assert intake.record(job.ticket, local.run(job))
    assert not intake.record(jobs[0].ticket, local.run(jobs[0]))  # answered once
    [(_, _, answers, _)] = intake.completed()
    whole = TaskEvaluator(EvalSettings.of(settings))
    arch = tuple(engine.space.architectures[0])
    seeds = [int(s) for s in msg.episode_seeds] or None
    for i, answer in enumerate(answers):
        one = whole.evaluate(TASK, arch, engine.decode(i), seeds, individual=i)
        assert (answer.fitness, answer.success, answer.steps, answer.returns, answer.successes) == (
            one.fitness, one.success, one.steps, one.returns, one.successes)


@pytest.mark.parametrize("individuals", [160, 60])
def test_a_host_cuts_individuals_only_as_far_as_its_workers_need(individuals):
    """The paper's E = 300 on 100 workers. Holding 160 individuals, a host hands out whole ones while they cover
    its workers and cuts only the tail; holding 60 (a 1,000-worker fleet's share), it cuts each into chunks of at
    most the episodes left over the workers: about ten jobs an individual, not one per worker (100)."""
    engine, settings = engine_and_settings(episodes=300)
    intake = LeaseIntake("e0", max_queue=1, max_parameters=10**6, workers=100)
    for lease in range(individuals // 4):
        msg = batch(engine, settings, lease_id=lease + 1)
        msg.episode_seeds = list(range(300))
        assert intake.offer(msg) is None
    jobs = hand_out(intake)
    sizes = [(j.job.episodes or (0, 300))[1] for j in jobs]
    covered = sorted((j.ticket[1], e) for j in jobs for e in episodes_of(j, 300))
    assert covered == sorted((lease, (row, e)) for lease in range(1, individuals // 4 + 1) for row in range(4)
                             for e in range(300)) and sizes[-1] == 1  # each episode once, down to single ones
    if individuals > 100:
        assert sizes[:60] == [300] * 60 and len(jobs) < 5 * individuals, (sizes[:70], len(jobs))
    else:
        assert max(sizes) <= individuals * 300 // 100 and len(jobs) < 12 * individuals, (max(sizes), len(jobs))


def test_the_intake_refuses_what_must_not_be_evaluated_and_drops_a_finished_runs_queue():
    engine, settings = engine_and_settings()
    stale = []
    intake = LeaseIntake("e0", max_queue=2, max_parameters=10**6, bound_run=lambda run: "run",
                         on_stale=lambda n, text: stale.append(n))
    assert intake.offer(batch(engine, settings, evaluator="e1"))[0] == "not_addressed_here"
    assert intake.offer(batch(engine, settings, run_id="other#1"))[0] == "foreign_run"
    bad = batch(engine, settings)
    bad.parameters = bad.parameters[:-1]
    assert intake.offer(bad)[0] == "wrong_length"
    assert intake.offer(batch(engine, settings, 1)) is None
    assert intake.offer(batch(engine, settings, 1))[0] == "duplicate_lease"
    assert intake.offer(batch(engine, settings, 2)) is None
    assert intake.offer(batch(engine, settings, 3))[0] == "queue_full"
    assert len(intake.queue) == 2 and stale == []
    assert intake.offer(batch(engine, settings, 4, run_id="run#2")) is None  # the run restarted: its old queue goes
    assert [m.lease_id for m in intake.queue] == [4] and stale == [2]


def test_a_lease_of_another_run_waits_a_claim_lease_to_be_taken_up_if_the_evaluator_comes_to_follow_its_run():
    """An evaluator that heard a refused evolver's claim before the owner's follows the owner once its claim
    arrives; the owner's leases that came in between are parked, then taken, not left to time out at the evolver.
    Parked leases of a run it never follows are dropped after ``park_s``."""
    engine, settings = engine_and_settings()
    following, now, stale = ["refused"], [0.0], []
    intake = LeaseIntake("e0", max_queue=2, max_parameters=10**6, bound_run=lambda run: following[0], park_s=5.0,
                         on_stale=lambda n, text: stale.append((n, text)), clock=lambda: now[0])
    assert intake.offer(batch(engine, settings, 1, run_id="owner#1")) is None  # parked, not refused
    assert intake.offer(batch(engine, settings, 1, run_id="owner#1"))[0] == "duplicate_lease"
    assert intake.offer(batch(engine, settings, 2, run_id="owner#1")) is None
    assert intake.offer(batch(engine, settings, 3, run_id="owner#1"))[0] == "foreign_run"  # room for max_queue
    assert not intake.busy and intake.next_job() is None and len(intake.parked) == 2
    following[0] = "owner"  # the owner's claim arrived
    now[0] = 4.0
    jobs = hand_out(intake)
    assert {job.ticket[:2] for job in jobs} == {("owner#1", 1), ("owner#1", 2)} and not intake.parked
    local = LocalEvaluators(fast=True)
    for job in jobs:
        assert intake.record(job.ticket, local.run(job))
    assert [answer.msg.lease_id for answer in intake.completed()] == [1, 2] and stale == []
    assert intake.offer(batch(engine, settings, 4, run_id="gone#1")) is None  # a run this evaluator never follows
    now[0] = 9.5
    assert intake.next_job() is None and not intake.parked
    assert stale == [(1, "dropped 1 leases of run 'gone#1' parked for 5 s: this evaluator follows run 'owner#1'")]


def test_a_held_out_lease_becomes_one_held_out_job():
    from amfea_ros.envs import HeldOutJob
    from amfea_ros.transport.messages import held_out_batch

    engine, settings = engine_and_settings()
    # a validation candidate's key (task x candidates + rank): the lease names the task, the key is its one id
    job = HeldOutJob.of(7, [TASK], 0, 1, engine.space.architectures[0], engine.decode(0), "relu_linear", 2)
    msg = held_out_batch(MSG_TYPES, Lease(5, "e0", [7], 0.0, held_out=job), "run#1")
    assert list(msg.task_indices) == [0] and list(msg.tasks) == [TASK] and list(msg.individual_ids) == [7]
    [work] = lease_jobs(msg, fast=True)
    assert work.settings is None
    assert (work.job.key, work.job.index, work.job.protocol, work.job.seed) == (7, 0, job.protocol, job.seed)
    np.testing.assert_array_equal(work.job.params, job.params)
    msg.individual_ids, msg.parameters, msg.group_sizes = [7, 8], [*msg.parameters, *msg.parameters], [2]
    assert LeaseIntake("e0", 4, 10**6).offer(msg)[0] == "bad_settings"  # held-out work: one policy a lease


def test_the_scheduler_leases_in_proportion_to_the_workers_an_evaluator_announces():
    engine, settings = engine_and_settings()
    sched = Scheduler(engine, TransportSettings(lease_size=1, individuals_per_worker=1), "run#1")
    assert sched.heartbeat("big", "h", 1, workers=3) is None and sched.heartbeat("small", "h", 2) is None
    sched.unleased.extend([0, 1, 2, 3])
    leases = sched.assign()
    assert sorted(le.evaluator_id for le in leases) == ["big", "big", "big", "small"]
    assert sched.heartbeat("odd", "h", 3, workers=10**6)[0] == "bad_heartbeat"


def wait_until(condition, seconds, what):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


def test_worker_processes_lose_nothing_when_one_is_killed_mid_episode():
    engine, settings = engine_and_settings(steps=400, goals="random", episodes=2)
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6)
    assert intake.offer(batch(engine, settings)) is None
    woken = []
    with WorkerProcesses(2, wake=lambda: woken.append(1), waiting_per_worker=0) as pool:  # every job on a worker
        pids = pool.pids
        assert len(set(pids)) == 2 and os.getpid() not in pids and pool.depth == 2
        for _ in range(4):
            assert pool.submit(intake.next_job())
        assert pool.free == 0 and pool.busy == 2
        held = pool.holding()
        assert sorted(len(tickets) for tickets in held.values()) == [2, 2]  # an idle worker is given a job first
        victim, tickets = next(iter(held.items()))
        os.kill(victim, signal.SIGKILL)
        results, lost = {}, []
        deadline = time.monotonic() + 120
        while len(results) < 4:
            assert time.monotonic() < deadline, (results, lost)
            done, gone = pool.collect()
            for t, result in done:
                assert t not in results
                results[t] = result
                intake.record(t, result)
            for job in gone:
                lost.append(job.ticket)
                intake.give_back(job)
            while pool.free:
                job = intake.next_job()
                if job is None:
                    break
                assert pool.submit(job)
            time.sleep(0.01)
        # both of its jobs come back, the one it ran and the one waiting in its pipe (unless it had ended the first)
        assert lost in (tickets, tickets[1:]) and pool.restarts == 1 and victim not in pool.pids and woken
    [(_, _, answers, _)] = intake.completed()
    assert [r.fitness for r in answers] == direct(engine, settings, [0, 1, 2, 3])


def test_evaluation_settings_go_onto_a_lease_and_back_unchanged():
    sent = EvalSettings(episodes=3, steps=77, goals="per_episode", seed=5, activation="tanh", early_success_bonus=2.5,
                        early_success_bonus_form="authors")
    msg = SimpleNamespace()
    sent.to_message(msg)
    assert vars(msg) == {"episodes": 3, "steps": 77, "goals": "per_episode", "seed": 5, "activation": "tanh",
                         "early_success_bonus": 2.5, "early_success_bonus_form": "authors", "fitness": "return"}
    assert EvalSettings.from_message(msg) == sent
    progress = EvalSettings(fitness="progress")
    progress.to_message(msg)
    assert msg.fitness == "progress" and EvalSettings.from_message(msg) == progress


def test_worker_processes_start_with_one_blas_thread_each_and_the_parent_keeps_its_own(monkeypatch):
    """Their numpy reads OMP_NUM_THREADS / OPENBLAS_NUM_THREADS at import, before any code of theirs runs: each
    worker is started with them (a worker is one core's work), the runner's pool and an evaluator's workers alike;
    the parent's environment is left as it was, so a process it starts later inherits nothing of them."""
    from amfea_ros.envs.pool import EvalJob, EvaluatorPool

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")  # a user's own value is kept, in the workers too

    def environ_of(pid):
        return dict(line.split("=", 1) for line in Path(f"/proc/{pid}/environ").read_text().split("\0") if "=" in line)

    with WorkerProcesses(1, fast=True) as pool:
        environ = environ_of(pool.pids[0])
    with EvaluatorPool(EvalSettings(steps=5), workers=1) as runner_pool:
        assert [key for key, _ in runner_pool.imap([EvalJob(7, "reach-v3", (39, 4), np.zeros(160))])] == [7]
        [pool_environ] = [environ_of(pid) for pid in runner_pool._executor._processes]
    for env in (environ, pool_environ):
        assert env.get("OMP_NUM_THREADS") == "1" and env.get("OPENBLAS_NUM_THREADS") == "3", \
            {k: v for k, v in env.items() if "THREADS" in k}
    assert "OMP_NUM_THREADS" not in os.environ and os.environ["OPENBLAS_NUM_THREADS"] == "3"


def test_simulated_workers_are_a_schedule_each_next_job_started_as_the_one_before_it_ends():
    """The fleet benchmark's workers: no thread a worker. Two workers of depth 2 take four jobs and refuse a fifth;
    the third and fourth start the instant the first two end; every result comes back with its ticket."""
    from amfea_ros.envs.pool import EvalJob
    from amfea_ros.envs.workers import SimulatedWorkers, WorkerJob

    settings, woken = EvalSettings(steps=5, episodes=2), []
    jobs = [WorkerJob(("lease", 1, row), EvalJob(row, TASK, (39, 4), np.full(160, float(row))), settings)
            for row in range(5)]
    pool = SimulatedWorkers(2, 0.05, wake=lambda: woken.append(1))
    try:
        assert all(pool.submit(job) for job in jobs[:4]) and pool.free == 0 and pool.busy == 2
        assert not pool.submit(jobs[4])
        results = {}
        wait_until(lambda: results.update(pool.collect()[0]) or len(results) == 4, 10, "four simulated jobs")
        assert sorted(results) == [job.ticket for job in jobs[:4]] and len(woken) == 4
        assert [results[job.ticket].fitness for job in jobs[:4]] == [-160.0 * row ** 2 for row in range(4)]
        assert all(r.steps == 10 and r.seconds == pytest.approx(0.1) for r in results.values())
        first, second = sorted(pool.intervals)[:2], sorted(pool.intervals)[2:]
        assert sorted(end for _, end in first) == sorted(start for start, _ in second)  # no gap between jobs
        assert pool.busy == 0 and pool.free == 4
    finally:
        pool.close()


def test_a_long_job_goes_only_to_an_idle_worker():
    """A job of more than PIPELINED_STEPS env steps never waits behind another in a worker (a generation's tail, or
    held-out policies, would be left on one worker while another idles); short ones do, up to the depth."""
    from amfea_ros.envs.pool import EvalJob
    from amfea_ros.envs.workers import PIPELINED_STEPS, SimulatedWorkers, WorkerJob

    long_settings = EvalSettings(steps=500, episodes=PIPELINED_STEPS // 500 + 1)
    short_settings = EvalSettings(steps=5, episodes=1)

    def job(row, settings):
        return WorkerJob(("lease", 1, row), EvalJob(row, TASK, (39, 4), np.zeros(160)), settings)

    with WorkerProcesses(2, waiting_per_worker=1) as pool:
        assert pool.room() == math.inf
        assert pool.submit(job(0, long_settings)) and pool.submit(job(1, long_settings))
        assert not pool.submit(job(2, long_settings)) and pool.free == 4  # room, but only behind a running job
        assert pool.room() == PIPELINED_STEPS
        assert pool.submit(job(3, short_settings)) and pool.submit(job(4, short_settings)) and pool.free == 2
        assert pool.waiting == 0 and pool.room() == PIPELINED_STEPS  # in the workers, behind their long jobs
        assert pool.submit(job(5, short_settings)) and pool.submit(job(6, short_settings)) and pool.free == 0
        assert pool.waiting == 2 and pool.room() == 0 and not pool.submit(job(7, short_settings))
        assert not pool.submit(job(8, long_settings))
    simulated = SimulatedWorkers(2, 10.0)
    try:
        assert simulated.room() == math.inf
        assert simulated.submit(job(0, long_settings)) and simulated.submit(job(1, long_settings))
        assert not simulated.submit(job(2, long_settings)) and simulated.free == 2
        assert simulated.room() == PIPELINED_STEPS
        assert simulated.submit(job(3, short_settings)) and simulated.free == 1
        assert simulated.submit(job(4, short_settings)) and simulated.room() == 0
    finally:
        simulated.close()


def test_a_pools_queue_feeds_its_workers_and_wakes_the_node_only_when_it_is_needed():
    """Beyond the 2 jobs a worker holds, the pool queues short jobs of its own (4 a worker) and its reader thread
    hands each to the first worker with room. The node is woken when the queue is down to one a worker (to refill
    it) or a worker has nothing to do, not for every result: 12 jobs on 2 workers wake it 7 times (the results that
    leave 2, 1 and 0 in the queue, and the 4 that follow). What no worker holds yet is given back on request."""
    engine, settings = engine_and_settings()
    intake = LeaseIntake("e0", max_queue=5, max_parameters=10**6)
    for lease_id in (1, 2, 3, 4, 5):
        assert intake.offer(batch(engine, settings, lease_id=lease_id)) is None
    woken = []
    with WorkerProcesses(2, wake=lambda: woken.append(1)) as pool:
        assert pool.free == 12 and pool.waiting_limit == 8
        jobs = [intake.next_job(pool.room()) for _ in range(12)]
        assert all(pool.submit(job) for job in jobs) and pool.room() == 0 and pool.free == 0
        assert pool.waiting == 8 and sorted(len(t) for t in pool.holding().values()) == [2, 2]
        results = {}
        wait_until(lambda: results.update(pool.collect()[0]) or len(results) == 12, 120, "12 results")
        assert sorted(results) == sorted(job.ticket for job in jobs) and len(woken) == 7, len(woken)
        for ticket, result in results.items():
            assert intake.record(ticket, result)
        assert pool.busy == 0 and pool.free == 12
        queued = [intake.next_job(pool.room()) for _ in range(6)]  # more, and a stop before the last two run
        assert all(pool.submit(job) for job in queued)
        assert [job.ticket for job in pool.drop_waiting()] == [job.ticket for job in queued[4:]]
        assert pool.waiting == 0
    answers = intake.completed()
    assert [a.rows for a in answers] == [[0, 1, 2, 3]] * 3
    assert [r.fitness for r in answers[0].results] == direct(engine, settings, [0, 1, 2, 3])


def test_a_lease_is_taken_up_only_when_the_workers_take_its_job_and_its_seconds_count_from_then():
    """The intake hands out only a job the workers take now (``next_job(room)``): a lease of long individuals
    waits whole in the queue while the workers are busy, and its answer's seconds count from its first job's hand-out,
    not from when the evaluator first looked at it."""
    from amfea_ros.envs.workers import PIPELINED_STEPS

    now = [0.0]
    engine, settings = engine_and_settings(steps=500, episodes=PIPELINED_STEPS // 500 + 1)
    intake = LeaseIntake("e0", max_queue=4, max_parameters=10**6, clock=lambda: now[0])
    msg = genotype_batch(MSG_TYPES, Lease(1, "e0", [0, 1], 0.0, generation=0), engine, settings, "run#1",
                         list(range(settings.evaluation.episodes)))
    assert intake.offer(msg) is None
    assert intake.next_job(PIPELINED_STEPS) is None and intake.next_job(0) is None
    assert len(intake.queue) == 0 and intake.active[0].started is None  # looked at, nothing handed out
    now[0] = 7.0
    first = intake.next_job(math.inf)
    assert first.ticket[2] == 0 and intake.active[0].started == 7.0
    assert intake.next_job(PIPELINED_STEPS) is None  # its second individual waits for an idle worker, untaken
    now[0] = 9.0
    second = intake.next_job(math.inf)
    assert second.ticket[2] == 1 and intake.next_job(math.inf) is None
    local = LocalEvaluators(fast=True)
    for job in (first, second):
        assert intake.record(job.ticket, local.run(job))
    now[0] = 12.0
    [answer] = intake.completed()
    assert answer.rows == [0, 1] and answer.seconds == 5.0
