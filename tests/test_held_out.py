"""Held-out success by Metaworld's own evaluation protocol: the per-task split equals Metaworld's vector-env
evaluation, Metaworld's scripted experts score as they should through the worker pool, training goals never meet the
held-out ones, and a run reports what a replay of its best policies measures."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from amfea_ros.envs import EvalSettings, EvaluatorPool
from amfea_ros.envs.held_out import HeldOutJob, PolicyAgent, evaluate_policy, held_out_env, protocol, scripted_policy

RUN = Path(__file__).resolve().parents[1] / "docs" / "results" / "levers_demo" / "default_s0"
"""A committed run (the default demo, seed 0)."""



def test_protocol_picks_the_suite_env_for_suites_and_custom_otherwise():
    from amfea_ros.core import MT10, MT50

    assert protocol(list(MT10)) == "MT10" and protocol(list(reversed(MT50))) == "MT50"
    assert protocol(["reach-v3", "reach-v3"]) == "custom" and protocol(list(MT10)[:9]) == "custom"


def test_each_task_alone_equals_metaworld_vector_evaluation_of_the_list():
    import gymnasium as gym
    from metaworld.evaluation import evaluation

    tasks = ["reach-v3", "push-v3", "window-open-v3"]
    alone = [evaluate_policy(scripted_policy(t), "custom", t, 5 + k, 3) for k, t in enumerate(tasks)]
    envs = gym.make_vec("Meta-World/custom-mt-envs", vector_strategy="sync", envs_list=tasks, seed=5)
    _, _, success, returns = evaluation(PolicyAgent([scripted_policy(t) for t in tasks]), envs, num_episodes=3)
    for k, task in enumerate(tasks):
        assert alone[k].success == success[task]
        assert alone[k].mean_return == pytest.approx(np.mean(returns[task]), rel=1e-12)


@pytest.mark.parametrize("benchmark", ["MT10", "MT1"])
def test_the_goal_sets_are_metaworlds_own_drawn_once_and_kept(tmp_path, monkeypatch, benchmark):
    """``suite_tasks`` gives ``metaworld.MT10(seed).train_tasks`` byte for byte, ``mt1_tasks`` ``metaworld.MT1(task,
    seed)``'s (a custom task list's held-out goals): drawn by Metaworld the first time, then encoded from the kept goal
    vectors in a new process; a damaged cache file is drawn again."""
    import hashlib
    import subprocess
    import sys

    import metaworld

    from amfea_ros.envs import metaworld_env

    monkeypatch.setenv("AMFEA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(metaworld_env, "_BENCHMARKS", {})
    function, args = ("suite_tasks", ("MT10", 1)) if benchmark == "MT10" else ("mt1_tasks", ("push-v3", 1))
    bench = metaworld.MT10(seed=1) if benchmark == "MT10" else metaworld.MT1("push-v3", seed=1)
    own = [(t.env_name, t.data) for t in bench.train_tasks]
    draws = []  # Metaworld's draw, counted (and made once: it is the same draw each time)
    monkeypatch.setattr(metaworld, benchmark, lambda *args, seed: draws.append(seed) or bench)
    assert [(t.env_name, t.data) for t in getattr(metaworld_env, function)(*args)] == own and draws == [1]
    (kept,) = tmp_path.glob(f"{benchmark}*-seed1-metaworld*.npz")
    check = (f"import hashlib, metaworld; from amfea_ros.envs.metaworld_env import {function}; "
             f"metaworld.{benchmark} = None; "  # a draw would fail: the tasks come from the kept vectors
             f"tasks = {function}{args!r}; "
             "print(hashlib.sha256(b''.join(t.env_name.encode() + t.data for t in tasks)).hexdigest())")
    digest = hashlib.sha256(b"".join(name.encode() + data for name, data in own)).hexdigest()
    env = {**os.environ, "AMFEA_CACHE_DIR": str(tmp_path)}
    assert subprocess.run([sys.executable, "-c", check], env=env, capture_output=True, text=True,
                          check=True).stdout.strip() == digest
    kept.write_bytes(kept.read_bytes()[:100])  # cut short: unreadable
    monkeypatch.setattr(metaworld_env, "_BENCHMARKS", {})
    assert [(t.env_name, t.data) for t in getattr(metaworld_env, function)(*args)] == own and draws == [1, 1]
    names = list(metaworld.env_dict.MT10_V3) if benchmark == "MT10" else ["push-v3"]
    assert metaworld_env._read_goal_vectors(kept, names) is not None  # written again


def test_scripted_experts_solve_mt10_held_out_through_the_pool_as_in_metaworld():
    import gymnasium as gym
    from metaworld.evaluation import evaluation

    from amfea_ros.core import MT10

    tasks = tuple(MT10)
    jobs = [HeldOutJob.of(k, tasks, k, 3, (), None, "tanh", 10) for k in range(len(tasks))]
    with EvaluatorPool(EvalSettings(), 2) as pool:
        results = dict(pool.imap(jobs))
    ours = {tasks[k]: r.success for k, r in results.items()}
    assert np.mean(list(ours.values())) >= 0.9, ours  # Metaworld's experts: ~98 % on MT10
    envs = gym.make_vec("Meta-World/MT10", vector_strategy="sync", seed=3)
    _, _, theirs, _ = evaluation(PolicyAgent([scripted_policy(t) for t in _names(envs)]), envs, num_episodes=10)
    assert ours == theirs


def _names(envs):
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    by_class = {cls.__name__: name for name, cls in ALL_V3_ENVIRONMENTS.items()}
    return [by_class[n] for n in envs.get_attr("task_name")]


def _lockstep(protocol_name: str, task: str, seed: int, policy, episodes: int) -> int:
    """Step the fast and the stock held-out env of ``task`` side by side under ``policy``; every observation,
    reward, end flag and success equal, bit for bit. Returns the steps compared."""
    fast = held_out_env(protocol_name, task, seed, fast=True)
    stock = held_out_env(protocol_name, task, seed, fast=False)
    try:
        assert type(fast.envs[0].unwrapped).__name__ == f"Fast{type(stock.envs[0].unwrapped).__name__}"
        (obs_f, _), (obs_s, _) = fast.reset(seed=seed), stock.reset(seed=seed)
        steps, ended = 0, 0
        while ended < episodes:
            assert np.array_equal(obs_f, obs_s), (task, steps)
            action = np.asarray(policy(obs_s[0]), dtype=np.float64)[None]
            out_f, out_s = fast.step(action), stock.step(action)
            obs_f, obs_s = out_f[0], out_s[0]
            for a, b in zip(out_f[1:4], out_s[1:4]):  # reward, terminated, truncated
                assert np.array_equal(a, b), (task, steps)
            _assert_same_info(out_f[4], out_s[4], (task, steps))
            steps += 1
            ended += int(out_s[2][0] or out_s[3][0])
        return steps
    finally:
        fast.close()
        stock.close()


def _assert_same_info(a: dict, b: dict, where) -> None:
    assert a.keys() == b.keys(), where
    for key in a:
        if key in ("t", "_t"):
            continue  # the episode statistics' wall-clock time
        if isinstance(a[key], dict):
            _assert_same_info(a[key], b[key], where)
        elif key == "success" or np.asarray(a[key]).dtype.kind in "fbiu":
            assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), (where, key)


def test_held_out_on_the_fast_path_is_bit_identical_to_metaworlds_own_classes():
    """A committed run's trained policies (some succeed on some goals, most do not) and Metaworld's experts (which
    end episodes at success), on MT10's suite envs and on a custom list: the fast held-out env gives the stock one's
    every observation, reward, end and success."""
    from amfea_ros.core import MT10
    from amfea_ros.orchestration.policyfile import load_policies

    served = load_policies(RUN / "best")
    steps = 0
    for p in served.policies:
        steps += _lockstep("MT10", p.task, 1, p.policy(), 2)
        steps += _lockstep("MT10", p.task, 1, scripted_policy(p.task), 2)
    assert [p.task for p in served.policies] == list(MT10)
    steps += _lockstep("custom", "reach-v3", 4, served.policies[0].policy(), 2)
    assert steps > 10 * 1000  # the trained policies' episodes mostly run the full 500 steps


def test_training_goals_never_meet_the_held_out_goals():
    import pickle

    from amfea_ros.core import MT10
    from amfea_ros.envs.metaworld_env import episode_seeds, goal_seed, make_env, seed_goal, suite_tasks
    from amfea_ros.settings import Settings

    held_out = {}
    validation_tasks = suite_tasks("MT10", Settings().evaluation.validation_seed)  # metaworld.MT10(seed)'s own
    for task in suite_tasks("MT10", 1):
        held_out.setdefault(task.env_name, []).append(pickle.loads(task.data)["rand_vec"])
    for name in MT10:
        env = make_env(name)
        seeds = [goal_seed(s, name) for s in range(3)] + [s for g in range(8) for s in episode_seeds(0, g, 3)]
        train = np.array([seed_goal(env, s) for s in seeds])
        goals = np.array(held_out[name])
        distance = np.abs(train[:, None, :] - goals[None, :, :]).max(axis=2)
        assert distance.min() > 1e-6, name
        assert len(np.unique(train, axis=0)) == len(seeds)  # the training draws differ from one another too
        validation = np.array([pickle.loads(t.data)["rand_vec"] for t in validation_tasks if t.env_name == name])
        distance = np.abs(validation[:, None, :] - goals[None, :, :]).max(axis=2)
        assert len(validation) == 50 and distance.min() > 1e-6, name  # deployment by validation: other goals too


def test_a_run_reports_held_out_success_that_a_replay_of_its_best_policies_measures(tmp_path):
    from amfea_ros.runlog import read_records
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    tasks = "reach-v3,window-close-v3"
    summary = run(Settings.from_flat(dict(tasks=tasks, pop_per_task=4, generations=2, steps=40, workers=2,
                                          held_out_episodes=4, held_out_every=1, held_out_subset_episodes=2,
                                          goals="random", episodes=2, output_dir=str(tmp_path))))
    records = read_records(tmp_path / "run_log.jsonl")
    assert [r["held_out_episodes"] for r in records] == [2, 2, 4]
    assert summary["held_out_success_per_task"] == records[-1]["held_out_success_per_task"]
    assert summary["held_out_success"] == pytest.approx(np.mean(summary["held_out_success_per_task"]))
    assert summary["training_success"] == pytest.approx(np.mean(summary["best_success"]))
    assert "mean_best_success" not in summary  # one key for one value
    for k, path in enumerate(sorted((tmp_path / "best").glob("*.npz"))):
        best = np.load(path)
        replay = HeldOutJob.of(k, tasks.split(","), k, 1, best["architecture"], best["params"],
                               str(best["activation"]), 4, fast=False).run()  # the run judged on the fast path
        assert replay.success == summary["held_out_success_per_task"][k]
    assert json.loads((tmp_path / "summary.json").read_text())["held_out_episodes"] == 4


def test_deployment_by_validation_deploys_the_candidate_metaworld_judges_best(tmp_path, capsys):
    from amfea_ros.core import load_engine
    from amfea_ros.envs.held_out import env_seed
    from amfea_ros.evaluate import main as evaluate
    from amfea_ros.policy.mlp import MLPPolicy
    from amfea_ros.runlog import read_records
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    tasks = ["drawer-close-v3", "window-close-v3"]
    settings = Settings.from_flat(dict(tasks=",".join(tasks), pop_per_task=6, generations=2, steps=40, workers=0,
                                       seed=1, held_out_episodes=3, validation_candidates=6, validation_episodes=3,
                                       output_dir=str(tmp_path)))
    summary = run(settings)
    records = read_records(tmp_path / "run_log.jsonl")
    last = records[-1]
    engine = load_engine(tmp_path / "checkpoint")
    seed = settings.evaluation.validation_seed
    steps, scores_of = 0, {}
    for k, task in enumerate(tasks):  # every candidate judged again, on Metaworld's own classes
        rows = engine.ranked(k)
        judged = [evaluate_policy(MLPPolicy(engine.space.architectures[k], engine.space.decode_flat(
            engine.population.genes[row], k), "relu"), "custom", task, env_seed(tasks, k, seed), 3, fast=False)
            for row in rows]
        scores = scores_of[k] = [r.success for r in judged]
        steps += sum(r.steps for r in judged)
        assert last["validation_rank"][k] == int(np.argmax(scores)) + 1
        assert last["validation_success"][k] == max(scores)
        assert engine.best(k)["individual_id"] == engine.population.ids[rows[int(np.argmax(scores))]]
    assert len(set(scores_of[0])) > 1  # the candidates' validation differs (drawer-close: 1.0 for most, not all)
    assert last["validation_env_steps"] == steps
    assert summary["env_steps_total"] == sum(r["env_steps"] for r in records) + steps
    for k, path in enumerate(sorted((tmp_path / "best").glob("*.npz"))):  # the deployed ones are on disk
        np.testing.assert_array_equal(np.load(path)["params"], engine.best(k)["params"])
    capsys.readouterr()
    assert evaluate([str(tmp_path), "--json", "--workers", "0"]) == 0  # and judged held-out
    judged = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert judged["held_out_success_per_task"] == summary["held_out_success_per_task"]
    by_fitness = [summary["held_out_success_per_task"][k] if rank == 1 else None  # the same policy where rank 1
                  for k, rank in enumerate(last["validation_rank"])]
    assert [b for b in by_fitness if b is not None] == [
        s for s, b in zip(last["held_out_success_by_fitness_per_task"], by_fitness) if b is not None]
    assert summary["validation_rank"] == last["validation_rank"]
