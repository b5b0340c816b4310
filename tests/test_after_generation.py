"""The phases after a generation, shared by the runner and the evolver (orchestration.jobs.AfterGeneration):
validation first where it is due, then the held-out evaluation of the policies it deployed, each folded into the
generation's record; nothing due, nothing asked."""

import numpy as np
from helpers import drive, quadratic_fitness

from amfea_ros.core import UnifiedSpace, architecture, make_engine
from amfea_ros.envs.held_out import HeldOutResult
from amfea_ros.orchestration.jobs import AfterGeneration
from amfea_ros.settings import Settings

TASKS = ["reach-v3", "push-v3"]


def finished_engine(settings):
    space = UnifiedSpace([architecture(t, settings.space.hidden) for t in TASKS])
    engine = make_engine(space, settings.algorithm, seed=0, task_names=TASKS)
    rng = np.random.default_rng(0)
    records = drive(engine, quadratic_fitness([rng.uniform(-0.1, 0.1, space.task_param_count(k)) for k in (0, 1)]))
    return engine, records[-1]


def result(success, steps=10):
    return HeldOutResult(success=success, mean_return=0.0, episodes=2, steps=steps, seconds=0.0)


def test_validation_then_held_out_of_what_it_deployed():
    settings = Settings.from_flat({"tasks": ",".join(TASKS), "pop_per_task": 4, "generations": 2,
                                   "validation_candidates": 3, "validation_episodes": 2, "held_out_episodes": 2})
    engine, record = finished_engine(settings)
    after = AfterGeneration(engine, settings, record)
    assert sorted(job.key for job in after.jobs) == list(range(6))  # 3 candidates of each task
    # validation favours each task's second by fitness
    after.deliver({key: result(1.0 if key % 3 == 1 else 0.0) for key in range(6)}, 1.5)
    assert record["validation_rank"] == [2, 2] and record["validation_time"] == 1.5
    keys = sorted(job.key for job in after.jobs)  # the deployed of each task, and its best by fitness (K + task)
    assert keys == [0, 1, 2, 3] and not after.done
    after.deliver({0: result(0.5), 1: result(1.0), 2: result(0.0), 3: result(0.0)}, 2.0)
    assert after.done and after.jobs is None
    assert record["held_out_success"] == 0.75 and record["held_out_success_by_fitness"] == 0.0


def test_nothing_due_mid_run_asks_nothing():
    settings = Settings.from_flat({"tasks": ",".join(TASKS), "pop_per_task": 4, "generations": 3,
                                   "held_out_every": 0})
    space = UnifiedSpace([architecture(t, settings.space.hidden) for t in TASKS])
    engine = make_engine(space, settings.algorithm, seed=0, task_names=TASKS)
    record = drive(engine, quadratic_fitness([np.zeros(space.task_param_count(k)) for k in (0, 1)]),
                   stop_after=1)[-1]
    after = AfterGeneration(engine, settings, record)
    assert after.done and "held_out_success" not in record
