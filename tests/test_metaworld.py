"""Real Metaworld scenes: goals, evaluation, faults, and evolution of a reach policy to success."""

import json

import numpy as np
import pytest

from amfea_ros.core import UnifiedSpace, architecture
from amfea_ros.envs import FAULT_FITNESS, EvalSettings, TaskEvaluator
from amfea_ros.envs.metaworld_env import episode_seeds, goal_position, goal_seed, make_env, seed_goal
from amfea_ros.runlog import TIMING_KEYS, read_records
from amfea_ros.runner import run
from amfea_ros.settings import Settings


def small_policy(task, seed=0):
    space = UnifiedSpace([architecture(task)])
    genes = np.random.default_rng(seed).uniform(0.45, 0.55, space.dim)
    return architecture(task), space.decode_flat(genes, 0)


def test_env_has_goal_in_observation_and_fixed_goal_is_deterministic():
    env = make_env("reach-v3")
    goal = seed_goal(env, goal_seed(0, "reach-v3"), freeze=True)
    obs, _ = env.reset()
    assert obs.shape == (39,)
    np.testing.assert_allclose(obs[-3:], goal_position(env))
    obs2, _ = env.reset()
    np.testing.assert_array_equal(obs, obs2)
    other = make_env("reach-v3")
    np.testing.assert_array_equal(seed_goal(other, goal_seed(0, "reach-v3"), freeze=True), goal)
    assert not np.array_equal(seed_goal(other, goal_seed(1, "reach-v3"), freeze=True), goal)


def test_fitness_is_median_return_and_success_any_step():
    arch, params = small_policy("reach-v3")
    fixed = TaskEvaluator(EvalSettings(episodes=3, steps=60))
    r = fixed.evaluate("reach-v3", arch, params)
    assert r.steps == 180 and len(r.returns) == 3 and r.returns[0] == r.returns[1] == r.returns[2]
    rnd = TaskEvaluator(EvalSettings(episodes=3, steps=60, goals="random"))
    seeds = episode_seeds(0, 4, 3)
    r1 = rnd.evaluate("reach-v3", arch, params, seeds)
    assert len(set(r1.returns)) == 3 and r1.fitness == pytest.approx(np.median(r1.returns))
    r2 = TaskEvaluator(EvalSettings(episodes=3, steps=60, goals="random")).evaluate("reach-v3", arch, params, seeds)
    assert r1.returns == r2.returns


def test_per_episode_goals_are_fresh_for_every_individual_and_reproducible():
    arch, params = small_policy("reach-v3")
    seeds = episode_seeds(0, 4, 3)
    fresh = TaskEvaluator(EvalSettings(episodes=3, steps=60, goals="per_episode"))
    first = fresh.evaluate("reach-v3", arch, params, seeds, individual=7)
    other = fresh.evaluate("reach-v3", arch, params, seeds, individual=8)
    shared = TaskEvaluator(EvalSettings(episodes=3, steps=60, goals="random")).evaluate("reach-v3", arch, params, seeds)
    again = TaskEvaluator(EvalSettings(episodes=3, steps=60, goals="per_episode")).evaluate(
        "reach-v3", arch, params, seeds, individual=7)
    assert not first.error and len(set(first.returns)) == 3
    assert not set(first.returns) & set(other.returns)  # the same policy, other goals: another individual's
    assert not set(first.returns) & set(shared.returns)  # not the generation's shared goals either
    assert again.returns == first.returns  # the same individual and generation: the same goals, in a fresh process
    missing = fresh.evaluate("reach-v3", arch, params, seeds)
    assert missing.fitness == FAULT_FITNESS and "individual" in missing.error


def test_faults_give_worst_fitness_and_the_evaluator_survives():
    arch, params = small_policy("reach-v3")
    ev = TaskEvaluator(EvalSettings(steps=20))
    bad = params.copy()
    bad[3] = np.nan
    assert ev.evaluate("reach-v3", arch, bad).fitness == FAULT_FITNESS
    assert ev.evaluate("reach-v3", arch, params[:-1]).error.startswith("bad parameters")

    class Exploding:
        def reset(self):
            raise RuntimeError("simulated MuJoCo instability")

    ev._envs["reach-v3"] = Exploding()
    res = ev.evaluate("reach-v3", arch, params)
    assert res.fitness == FAULT_FITNESS and "instability" in res.error
    assert ev.evaluate("reach-v3", arch, params).fitness > 0  # env rebuilt


def test_early_success_bonus_ends_episode():
    from amfea_ros.envs.rollout import run_episode

    env = make_env("reach-v3")
    seed_goal(env, goal_seed(0, "reach-v3"), freeze=True)

    class Scripted:  # move straight to the goal read from the observation
        def __call__(self, obs):
            return np.clip(np.r_[(obs[-3:] - obs[:3]) * 10, 0.0], -1, 1)

    ret, ok, steps = run_episode(env, Scripted(), 150, early_success_bonus=10.0)
    plain, ok2, steps2 = run_episode(env, Scripted(), 150)
    assert ok and ok2 and steps < 150 and steps2 == 150
    assert ret > 10.0 * (150 - steps)


def test_the_authors_bonus_form_pays_target_reward_per_step_left_where_the_env_has_one():
    """``authors``: bonus x target_reward x (S - t) at the first success, step t (0-based), as the authors'
    ``MujocoEnv.test``; an env without ``target_reward`` (reach) still ends at success, with no bonus."""
    from metaworld.policies import ENV_POLICY_MAP

    from amfea_ros.envs.rollout import run_episode

    for task in ("drawer-close-v3", "reach-v3"):
        env = make_env(task)
        seed_goal(env, goal_seed(0, task), freeze=True)
        expert = ENV_POLICY_MAP[task]()
        plain, ok, full = run_episode(env, expert.get_action, 150)
        ret, ok2, ran = run_episode(env, expert.get_action, 150, 0.75, "authors")
        _, _, ran_per_step = run_episode(env, expert.get_action, 150, 10.0, "per_step")
        assert ok and ok2 and full == 150 and ran == ran_per_step < 150
        obs, _ = env.reset()  # the same episode by hand: rewards up to the first success, at step t
        rewards = []
        for t in range(150):  # noqa: B007  (t, the success step, is read below)
            obs, reward, _, _, info = env.step(expert.get_action(obs))
            rewards.append(reward)
            if info["success"]:
                break
        target = getattr(env, "target_reward", 0.0)
        assert (target > 1000) == (task == "drawer-close-v3") and t == ran - 1
        assert ret == pytest.approx(sum(rewards) + 0.75 * target * (150 - t), rel=1e-12)


def reach_config(tmp_path, generations, **kw):
    """A small reach run. Genes start near the box centre: at this budget that solves reach on most seeds, genes
    uniform over the box (the default) on fewer (the ``init`` experiment of docs/results.md)."""
    return Settings.from_flat(dict(tasks="reach-v3", pop_per_task=16, generations=generations, steps=120, seed=0,
                                   workers=2, output_dir=str(tmp_path), held_out_episodes=0, init_weight_scale=0.1,
                                   **kw))


def test_reach_is_solved_within_budget(tmp_path):
    summary = run(reach_config(tmp_path, 20))
    records = read_records(tmp_path / "run_log.jsonl")
    assert summary["best_success"] == [1.0]
    assert max(r["best_success"][0] for r in records) == 1.0
    assert records[-1]["env_steps_total"] <= 16 * 21 * 120
    data = np.load(next((tmp_path / "best").glob("*.npz")))
    ev = TaskEvaluator(EvalSettings(steps=120, seed=0))
    res = ev.evaluate("reach-v3", tuple(data["architecture"]), data["params"])
    assert res.fitness == pytest.approx(float(data["fitness"])) and res.success == 1.0


def strip_timing(records):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in records]


def test_same_seed_same_log_and_resume_equals_uninterrupted(tmp_path):
    def cfg(out, generations, resume=False):
        return Settings.from_flat(dict(
            tasks="reach-v3,drawer-close-v3,reach-v3", shared_layers=3, pop_per_task=4, generations=generations,
            steps=40, seed=3, goals="random", episodes=2, workers=2, output_dir=str(out), checkpoint_every=2,
            resume=resume, held_out_episodes=0))

    run(cfg(tmp_path / "a", 5))
    run(cfg(tmp_path / "b", 5))
    a = strip_timing(read_records(tmp_path / "a" / "run_log.jsonl"))
    assert len(a) == 6 and a == strip_timing(read_records(tmp_path / "b" / "run_log.jsonl"))
    run(cfg(tmp_path / "c", 2))
    with open(tmp_path / "c" / "run_log.jsonl", "a") as f:
        f.write('{"generation": 3, "half')  # a record cut off by a crash
    run(cfg(tmp_path / "c", 5, resume=True))
    assert strip_timing(read_records(tmp_path / "c" / "run_log.jsonl")) == a


def test_randomized_goals_reevaluate_the_survivors_unless_told_not_to(tmp_path):
    """Each generation evaluates the offspring and, by default, the survivors again on the same goals (2 P
    evaluations); ``reevaluate_survivors`` false evaluates the offspring alone (P), as the authors' code does."""
    steps = {}
    for again in (True, False):
        out = tmp_path / str(again)
        run(Settings.from_flat(dict(tasks="reach-v3", pop_per_task=4, generations=2, steps=20, goals="random",
                                    episodes=1, workers=0, held_out_episodes=0, reevaluate_survivors=again,
                                    output_dir=str(out))))
        records = read_records(out / "run_log.jsonl")
        steps[again] = [b["env_steps_total"] - a["env_steps_total"] for a, b in zip(records, records[1:])]
    assert steps[True] == [2 * 4 * 20] * 2 and steps[False] == [4 * 20] * 2


def test_the_relative_frame_reads_metaworlds_observation_from_the_hand(tmp_path):
    """On a real observation, ``T x`` holds the hand, the object and the goal as offsets from the hand and the change
    since the last frame; a run with ``input_frame relative`` (and rollout ranges of ``T x``) keeps the frame in its
    checkpoint, and its best policy files hold the networks the engine decodes, on raw observations."""
    from amfea_ros.core import load_engine
    from amfea_ros.envs.metaworld_env import make_env, seed_goal
    from amfea_ros.envs.normaliser import observed_ranges, relative_frame, rollout_normaliser

    frame = relative_frame()
    env = make_env("push-v3", max_steps=20)
    seed_goal(env, 5, freeze=True)
    first, _ = env.reset()
    obs, *_ = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
    z = frame @ obs
    np.testing.assert_allclose(z[:4], obs[:4])
    np.testing.assert_allclose(z[7:11], obs[7:11])  # the object's quaternion as it is
    np.testing.assert_allclose(z[11:14], -obs[:3], atol=1e-12)  # push has no second object: its zeros read -hand
    np.testing.assert_allclose(z[4:7], env._get_pos_objects()[:3] - obs[:3], atol=1e-12)
    np.testing.assert_allclose(z[36:39], env._target_pos - obs[:3], atol=1e-12)
    np.testing.assert_allclose(z[18:21], obs[:3] - first[:3], atol=1e-12)
    assert np.linalg.norm(z[18:21]) > 1e-4 and np.allclose((frame @ first)[18:36], 0.0)  # no change at a reset
    env.close()
    low, high = observed_ranges("push-v3", 40, 2, frame)
    assert np.all(high[36:39] - low[36:39] > 0.01)  # the hand moves, so its offset to the goal does
    run(Settings.from_flat(dict(tasks="push-v3", pop_per_task=4, generations=1, steps=40, seed=2, workers=0,
                                held_out_episodes=0, input_frame="relative", obs_norm="rollout",
                                output_dir=str(tmp_path))))
    engine = load_engine(tmp_path / "checkpoint")
    np.testing.assert_array_equal(engine.space.input_frames[0], frame)
    np.testing.assert_array_equal(engine.space.input_normalisers[0][0], rollout_normaliser("push-v3", 40, 2, frame)[0])
    best = np.load(next((tmp_path / "best").glob("*.npz")))
    np.testing.assert_array_equal(best["params"], engine.best(0)["params"])
    genes = engine.population.genes[int(engine.ranked(0)[0])]
    (w, b), *_ = engine.space.decode(genes, 0, np.float64)  # the first layer a policy file holds, on raw inputs
    (w_genes, b_genes), *_ = engine.space.split_flat(engine.space.genes_to_params(genes[engine.space.task_genes[0]]), 0)
    shift, scale = engine.space.input_normalisers[0]
    np.testing.assert_allclose(w @ obs + b, w_genes @ ((frame @ obs - shift) / scale) + b_genes, rtol=1e-9, atol=1e-9)
    assert not np.allclose(w, w_genes)
    assert json.loads((tmp_path / "config.json").read_text())["space"]["input_frame"] == "relative"


def test_rollout_normaliser_is_reproducible_and_covers_what_its_rollouts_saw(tmp_path):
    """The ranges come from the task alone (its goals, the run seed): the same call twice gives the same vectors,
    every observed value lies in shift ± scale, and a run with ``obs_norm rollout`` keeps them in its checkpoint
    and judges its best policies as the engine decodes them."""
    from amfea_ros.core import load_engine
    from amfea_ros.envs.normaliser import MIN_SCALE, observed_ranges, rollout_normaliser

    shift, scale = rollout_normaliser("window-open-v3", 60, 4)
    again = rollout_normaliser("window-open-v3", 60, 4)
    np.testing.assert_array_equal(shift, again[0])
    np.testing.assert_array_equal(scale, again[1])
    low, high = observed_ranges("window-open-v3", 60, 4)
    assert np.all(low >= shift - scale - 1e-12) and np.all(high <= shift + scale + 1e-12)
    assert scale.min() == MIN_SCALE and scale[:3].min() > 0.1  # the hand moves across the workspace
    assert not np.array_equal(rollout_normaliser("window-open-v3", 60, 5)[0], shift)
    run(Settings.from_flat(dict(tasks="window-open-v3", pop_per_task=4, generations=1, steps=60, seed=4, workers=0,
                                held_out_episodes=0, obs_norm="rollout", output_dir=str(tmp_path))))
    engine = load_engine(tmp_path / "checkpoint")
    (saved_shift, saved_scale), = engine.space.input_normalisers
    np.testing.assert_array_equal(saved_shift, shift)
    np.testing.assert_array_equal(saved_scale, scale)
    best = np.load(next((tmp_path / "best").glob("*.npz")))
    np.testing.assert_array_equal(best["params"], engine.best(0)["params"])
    assert json.loads((tmp_path / "config.json").read_text())["space"]["obs_norm"] == "rollout"


def _hover(height: float):
    """A policy that holds the hand ``height`` above the object with the gripper open (obs[4:7] is the object)."""
    def act(obs):
        return np.clip(np.r_[(obs[4:7] + [0.0, 0.0, height] - obs[:3]) * 10, -1.0], -1, 1)
    return act


def test_the_progress_fitness_pays_little_for_hovering_where_the_return_pays_much():
    """push-v3's return pays for hovering over the puck: about half of what Metaworld's scripted push earns, which
    cages, carries and succeeds. The progress fitness pays hovering less than a tenth of the push, ends the episode
    at its first success, and stays in [0, 12]."""
    from metaworld.policies import ENV_POLICY_MAP

    from amfea_ros.envs.rollout import run_episode
    from amfea_ros.fitness.progress import WEIGHTS

    env = make_env("push-v3", max_steps=200)
    seed_goal(env, goal_seed(3, "push-v3"), freeze=True)
    expert = ENV_POLICY_MAP["push-v3"]().get_action
    hover_return, hover_ok, _ = run_episode(env, _hover(0.04), 200)
    push_return, push_ok, push_steps = run_episode(env, expert, 200)
    hover_score, _, hover_steps = run_episode(env, _hover(0.04), 200, fitness="progress")
    push_score, push_ok2, push_score_steps = run_episode(env, expert, 200, fitness="progress")
    assert push_ok and push_ok2 and not hover_ok
    assert hover_return > 0.4 * push_return, (hover_return, push_return)  # what the return pays for hovering
    assert hover_score < 0.1 * push_score and push_score > WEIGHTS["success"], (hover_score, push_score)
    assert hover_steps == 200 and push_score_steps < push_steps == 200  # ends at the first success
    assert 0 <= hover_score and push_score <= sum(WEIGHTS.values())


def test_the_progress_score_counts_the_best_of_the_episode_and_refuses_an_env_without_its_keys():
    from amfea_ros.fitness import ProgressScore
    from amfea_ros.fitness.progress import WEIGHTS

    score = ProgressScore(10)
    info = {"grasp_success": 0.0, "in_place_reward": 0.2, "obj_to_target": 0.4, "success": 0.0}
    assert not score.add(1.0, info)
    assert not score.add(3.0, {**info, "in_place_reward": 0.9, "obj_to_target": 0.1, "grasp_success": 1.0})
    assert not score.add(0.0, {**info, "obj_to_target": 0.6})  # moving away again keeps the best
    terms = score.terms
    assert terms == {"shaping": 4.0 / 100, "grasp": 1.0, "place": 0.9, "closed": 0.75, "success": 0.0, "early": 0.0}
    assert score.add(0.0, {**info, "success": 1.0}) and score.success_step == 3 and score.terms["early"] == 0.7
    assert score.value == pytest.approx(sum(WEIGHTS[k] * v for k, v in score.terms.items()))
    door = ProgressScore(5)  # a task reporting no distance (door-open: obj_to_target 0) closes nothing
    door.add(0.0, {**info, "obj_to_target": 0.0})
    assert door.terms["closed"] == 0.0
    with pytest.raises(KeyError, match="in_place_reward"):
        ProgressScore(5).add(0.0, {"success": 0.0, "grasp_success": 0.0, "obj_to_target": 0.1})


def test_the_progress_fitness_and_the_bonus_are_refused_together():
    from amfea_ros.settings import Settings

    with pytest.raises(ValueError, match="early_success_bonus"):
        EvalSettings(fitness="progress", early_success_bonus=10.0)
    with pytest.raises(ValueError, match="early_success_bonus"):
        Settings.from_flat({"fitness": "progress", "early_success_bonus": 10.0})
    with pytest.raises(ValueError, match="fitness"):
        EvalSettings(fitness="median")
