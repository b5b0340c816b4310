"""The fast stepping path against stock Metaworld 3.1.1, on all 50 MT50 tasks.

No tolerance: observations, rewards, every ``info`` value and the truncation flag must be bit-identical, because the
fast path performs the same floating-point operations in the same order (see ``amfea_ros/envs/fast.py``). Each task is
driven for 200 steps by each of three policies — Metaworld's scripted expert, uniform random actions, a random tanh
MLP — under randomized goals (the third episode returns to the first goal, so cached resets are exercised too), and by
the expert and the MLP under the task's fixed goal (the reset path without a goal set, the second episode from the
cached reset; random actions take the same steps under either goal mode).
"""

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from amfea_ros.core import MT50, UnifiedSpace, architecture
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.envs.fast import FastRotation
from amfea_ros.policy.mlp import MLPPolicy

STEPS = 200


def policies(task: str):
    from metaworld.policies import ENV_POLICY_MAP

    expert = ENV_POLICY_MAP[task]()
    rng = np.random.default_rng(7)
    random_actions = rng.uniform(-1, 1, (STEPS, 4)).astype(np.float32)
    space = UnifiedSpace([architecture(task)])
    mlp = MLPPolicy(architecture(task), space.decode_flat(rng.uniform(0.3, 0.7, space.dim), 0))
    return [
        ("expert", lambda obs, t: expert.get_action(obs)),
        ("random", lambda obs, t: random_actions[t]),
        ("mlp", lambda obs, t: mlp(obs)),
    ]


def rollout(env, policy) -> list:
    obs, info = env.reset()
    trace = [obs, sorted(info.items())]
    for t in range(STEPS):
        obs, reward, terminated, truncated, info = env.step(policy(obs, t))
        trace.append((obs, reward, terminated, truncated, sorted(info.items())))
    return trace


def assert_same(stock, fast, where: str) -> None:
    assert len(stock) == len(fast)
    for t, (a, b) in enumerate(zip(stock, fast)):
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b), f"{where}: reset observation differs"
            continue
        if isinstance(a, list):
            assert a == b, f"{where}: reset info differs"
            continue
        (obs_a, *rest_a), (obs_b, *rest_b) = a, b
        assert obs_a.dtype == obs_b.dtype and np.array_equal(obs_a, obs_b), f"{where}: observation at step {t}"
        assert rest_a == rest_b, f"{where}: reward/flags/info at step {t}: {rest_a} != {rest_b}"


def drive(task: str, goals: str, fast: bool) -> list:
    evaluator = TaskEvaluator(EvalSettings(steps=STEPS, goals=goals, seed=3), fast=fast)
    env = evaluator.env(task)
    goal_seeds = [11, 12, 11]  # randomized mode: the third episode returns to the first goal
    traces = []
    drivers = policies(task) if goals == "random" else policies(task)[::2]  # fixed: the expert and the MLP
    for (name, policy), seed in zip(drivers, goal_seeds):
        if goals == "random":
            evaluator._set_goal(env, task, seed)
        traces.append((name, rollout(env, policy)))
    return traces


def compare(task: str) -> str:
    """'' when the fast env equals stock on ``task``, else what differs."""
    try:
        for goals in ("fixed", "random"):
            stock, fast = drive(task, goals, fast=False), drive(task, goals, fast=True)
            for (name, a), (_, b) in zip(stock, fast):
                assert_same(a, b, f"{task} {goals} goal, {name} policy")
    except AssertionError as exc:
        return str(exc).splitlines()[0]
    return ""


def test_fast_env_is_bit_identical_to_stock_on_all_mt50_tasks():
    # the 50 tasks are independent: spread them over the cores, collect every difference
    with ProcessPoolExecutor(max(1, min(4, os.cpu_count() or 1)), mp_context=mp.get_context("spawn")) as pool:
        problems = [p for p in pool.map(compare, MT50) if p]
    assert not problems, "\n".join(problems)


def test_fast_env_is_a_subclass_of_the_stock_task_class():
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    evaluator = TaskEvaluator(EvalSettings(), fast=True)
    env = evaluator.env("push-v3")
    assert isinstance(env, ALL_V3_ENVIRONMENTS["push-v3"]) and type(env) is not ALL_V3_ENVIRONMENTS["push-v3"]
    assert type(TaskEvaluator(EvalSettings(), fast=False).env("push-v3")) is ALL_V3_ENVIRONMENTS["push-v3"]


def test_fast_rotation_matches_scipy_and_defers_on_bad_matrices():
    from scipy.spatial.transform import Rotation

    matrices = np.concatenate([
        Rotation.random(3000, random_state=1).as_matrix(),
        Rotation.from_rotvec(np.random.default_rng(2).normal(0, 1e-4, (500, 3))).as_matrix(),
        np.eye(3)[None],
        Rotation.from_euler("z", [[np.pi], [-np.pi / 2], [np.pi / 2]]).as_matrix(),
    ])
    for m in matrices:
        assert np.array_equal(FastRotation.from_matrix(m).as_quat(), Rotation.from_matrix(m).as_quat())
    skewed = np.diag([1.0, 1.0, 1.001])  # not orthonormal: scipy orthogonalises, and so do we by deferring to it
    assert np.array_equal(FastRotation.from_matrix(skewed).as_quat(), Rotation.from_matrix(skewed).as_quat())
    with pytest.raises(ValueError):
        FastRotation.from_matrix(np.diag([1.0, 1.0, -1.0]))  # improper: scipy's error
