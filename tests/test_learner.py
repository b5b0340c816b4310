"""Evolution guided by a learned critic (``learner`` td3): transitions recorded as the episodes ran, the replay
buffer's window and files, the actor that is the policy its genes decode to, offers in the search, and a run with a
learner that resumes bit for bit."""

import json

import numpy as np
import pytest
import torch

from amfea_ros.core import AMFEAConfig, UnifiedSpace, make_engine
from amfea_ros.core.es import CENTRE, OFFERED
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.envs.rollout import TRANSITION_KEYS
from amfea_ros.learn.config import LearnerSettings
from amfea_ros.learn.guide import check_learner
from amfea_ros.learn.replay import ReplayBuffer
from amfea_ros.learn.td3 import TaskTD3
from amfea_ros.policy.mlp import ACTIVATIONS, MLPPolicy
from amfea_ros.runlog import DEPLOYMENT_KEYS, read_records
from amfea_ros.settings import Settings


def test_transitions_are_the_episode_as_it_ran():
    ev = TaskEvaluator(EvalSettings(steps=30, seed=3))
    rng = np.random.default_rng(0)
    arch = (39, 8, 4)
    params = rng.uniform(-0.5, 0.5, 39 * 8 + 8 + 8 * 4 + 4)
    plain = ev.evaluate("push-v3", arch, params)
    traced = ev.evaluate("push-v3", arch, params, record=True)
    assert plain.transitions is None and traced.fitness == plain.fitness
    tr = traced.transitions
    assert sorted(tr) == sorted(TRANSITION_KEYS) and tr["reward"].shape == (30,) and tr["obs"].shape == (30, 39)
    assert float(tr["reward"].astype(np.float64).sum()) == pytest.approx(traced.returns[0], rel=1e-5)
    np.testing.assert_array_equal(tr["fitness"], tr["reward"])  # the return: each step pays its reward
    np.testing.assert_array_equal(tr["next_obs"][:-1], tr["obs"][1:])  # one trajectory, step after step
    policy = MLPPolicy(arch, params, "relu_linear")
    np.testing.assert_allclose(tr["action"], policy(tr["obs"]), atol=1e-6)


@pytest.mark.parametrize("fitness,bonus", [("return", 10.0), ("progress", 0.0)])
def test_the_fitness_shares_of_an_episode_sum_to_its_fitness(fitness, bonus):
    ev = TaskEvaluator(EvalSettings(steps=200, seed=1, fitness=fitness, early_success_bonus=bonus))
    arch = (39, 4)
    w = np.zeros((4, 39))
    w[:3, 36:39], w[:3, 0:3] = 10 * np.eye(3), -10 * np.eye(3)  # the hand steered to the goal
    result = ev.evaluate("reach-v3", arch, np.concatenate([w.ravel(), np.zeros(4)]), record=True)
    assert result.successes == [True] and result.steps < 200
    shares = result.transitions["fitness"].astype(np.float64)
    assert shares.sum() == pytest.approx(result.fitness, rel=1e-5) and shares.size == result.steps
    assert fitness == "return" or np.all(shares >= -1e-6)  # the progress score only grows


def chunk(rng, n, value):
    return {"obs": np.full((n, 3), value), "action": rng.uniform(-1, 1, (n, 2)), "reward": np.full(n, value),
            "fitness": np.full(n, -value), "next_obs": np.full((n, 3), value + 1)}


def test_the_buffer_keeps_its_window_and_rebuilds_it_from_the_run_folder(tmp_path):
    rng = np.random.default_rng(1)
    buf = ReplayBuffer(2, generations=3)
    for g in range(6):
        buf.add(g, [chunk(rng, 4 + g, g), chunk(rng, 2, 10 + g)])
        buf.write_chunk(tmp_path, g)
    assert sorted(buf.chunks) == [3, 4, 5] and buf.sizes().tolist() == [7 + 8 + 9, 6]
    assert set(np.unique(buf.views()[0]["reward"])) == {3.0, 4.0, 5.0}
    batch = buf.sample(np.random.default_rng(0), 50)
    assert batch["obs"].shape == (2, 50, 3) and set(np.unique(batch["reward"][1])) <= {13.0, 14.0, 15.0}
    buf.prune(tmp_path, 5)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"transitions_g00000{g}.npz" for g in (3, 4, 5)]
    again = ReplayBuffer(2, generations=3)
    again.load(tmp_path, 5)
    for a, b in zip(buf.views(), again.views()):
        for key in TRANSITION_KEYS:
            np.testing.assert_array_equal(a[key], b[key])
    with pytest.raises(FileNotFoundError, match="generation 6"):
        again.load(tmp_path, 6)


def framed_space(tasks=2):
    rng = np.random.default_rng(2)
    frame = np.eye(6) + rng.uniform(-0.3, 0.3, (6, 6))
    norm = (rng.uniform(-1, 1, 6), rng.uniform(0.2, 2.0, 6))
    return UnifiedSpace([(6, 5, 3)] * tasks, input_normalisers=[norm] * tasks, input_frames=[frame] * tasks)


@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_the_actor_is_the_policy_its_genes_decode_to_before_and_after_learning(activation):
    space = framed_space()
    rng = np.random.default_rng(3)
    genes = rng.uniform(0.3, 0.7, (2, space.dim))
    agents = TaskTD3(space, activation, genes, LearnerSettings(learner="td3", learner_hidden=16), seed=0)
    obs = rng.normal(size=(2, 40, 6)).astype(np.float32)
    for step in range(2):
        with torch.no_grad():
            acted = agents.actor(agents.inputs(torch.from_numpy(obs))).numpy()
        for k in range(2):
            decoded = MLPPolicy(space.architectures[k], space.decode_flat(agents.actor_genes(k, genes[k]), k),
                                activation)
            np.testing.assert_allclose(acted[k], decoded(obs[k]), atol=2e-5)
        reward = rng.uniform(0, 10, (2, 32)).astype(np.float32)
        batch = {"obs": obs[:, :32], "action": rng.uniform(-1, 1, (2, 32, 3)).astype(np.float32), "reward": reward,
                 "fitness": reward, "next_obs": obs[:, 8:]}
        for _ in range(20):
            agents.update(batch)  # the actor moves, inside the genes' box
        assert step or not np.allclose(agents.actor_params(0), space.genes_to_params(genes[0][space.task_genes[0]]))


def test_an_offer_is_evaluated_with_the_next_batch_and_becomes_the_centre_where_it_wins():
    space = UnifiedSpace([(4, 3, 2)] * 2)
    engine = make_engine(space, AMFEAConfig(search="ars", pop_per_task=2, generations=3, es_directions=2))
    requests = engine.ask()
    engine.tell([r.individual_id for r in requests], np.arange(len(requests), dtype=float))
    rng = np.random.default_rng(4)
    offers = rng.uniform(0.2, 0.8, (2, space.dim))
    for k in range(2):
        engine.offer(k, offers[k])
    batch = engine.batch if engine.batch is not None else None
    assert batch is None
    requests = engine.ask()
    with pytest.raises(ValueError, match="next batch"):
        engine.offer(0, offers[0])
    role = engine.state.search["role"]
    rows = np.flatnonzero(role == OFFERED)
    assert engine.batch.skill[rows].tolist() == [0, 1]
    np.testing.assert_array_equal(engine.batch.genes[rows], offers.astype(np.float32))
    fitness = np.zeros(len(requests))
    fitness[rows[0]] = 5.0  # task 0's offer beats its centre (0), task 1's does not
    fitness[rows[1]] = -1.0
    record = engine.tell([r.individual_id for r in requests], fitness)[0]
    assert record["offered_became_centre"] == [True, False] and record["offered_fitness"] == [5.0, -1.0]
    np.testing.assert_array_equal(engine.means[0], offers[0].astype(np.float32))
    assert not np.allclose(engine.means[1], offers[1])
    assert np.sum(engine.state.search["role"] == CENTRE) == 2
    assert not np.any(engine.state.search["offered"])  # taken once


def test_a_learner_needs_the_evolution_strategy():
    with pytest.raises(ValueError, match="needs search ars"):
        check_learner(Settings.from_flat({"learner": "td3", "search": "ga"}))
    with pytest.raises(ValueError, match="one network architecture"):
        TaskTD3(UnifiedSpace([(4, 3, 2), (4, 2)]), "tanh", np.full((2, 100), 0.5), LearnerSettings(), 0)


def strip(records):
    return [{k: v for k, v in r.items() if k not in DEPLOYMENT_KEYS} for r in records]


def test_a_run_with_a_learner_stopped_mid_generation_and_resumed_is_the_uninterrupted_run(tmp_path, monkeypatch):
    import amfea_ros.runner as runner

    flat = dict(tasks="reach-v3,push-v3", search="ars", pop_per_task=2, es_directions=2, es_migrants=1, steps=25,
                hidden_layers="8", activation="tanh", goals="random", learner="td3", learner_updates=6,
                learner_batch=32, learner_hidden=16, learner_buffer_generations=2, workers=0, held_out_episodes=1,
                held_out_every=0, generations=4)
    runner.run(Settings.from_flat(dict(flat, output_dir=str(tmp_path / "whole"))))
    real, told = runner.EvaluatorPool.imap, [0]

    def stop_in_generation_2(self, jobs):
        for item in real(self, jobs):
            told[0] += 1
            if told[0] == 12 + 16 + 5:  # generation 0 (12), 1 (16), then 5 of generation 2's
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(runner.EvaluatorPool, "imap", stop_in_generation_2)
    with pytest.raises(KeyboardInterrupt):
        runner.run(Settings.from_flat(dict(flat, output_dir=str(tmp_path / "cut"))))
    monkeypatch.setattr(runner.EvaluatorPool, "imap", real)
    assert torch.load(tmp_path / "cut" / "learner" / "agents_g000001.pt", weights_only=False)["pending"]
    runner.run(Settings.from_flat(dict(flat, output_dir=str(tmp_path / "cut"), resume=True)))
    whole, cut = (read_records(tmp_path / name / "run_log.jsonl") for name in ("whole", "cut"))
    assert len(whole) == 5 and strip(cut) == strip(whole)
    assert whole[1]["offered_fitness"][0] is not None and whole[-2]["learner_updates_total"] == 6 * 4  # generations 0-3
    for key, value in np.load(tmp_path / "whole" / "checkpoint.npz").items():
        np.testing.assert_array_equal(np.load(tmp_path / "cut" / "checkpoint.npz")[key], value, err_msg=key)
    files = sorted(p.name for p in (tmp_path / "whole" / "learner").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "cut" / "learner").iterdir())
    assert files == ["agents_g000004.pt", "transitions_g000003.npz", "transitions_g000004.npz"]
    a, b = (torch.load(tmp_path / name / "learner" / files[0], weights_only=False)["agents"]
            for name in ("whole", "cut"))
    for part in ("actor", "critic", "critic_target"):
        for key in a[part]:
            assert torch.equal(a[part][key], b[part][key]), (part, key)
    assert json.loads((tmp_path / "cut" / "summary.json").read_text())["complete"]


def test_an_evolver_node_refuses_a_learner_before_it_writes_anything(tmp_path):
    from ros_helpers import Procs, require_ros, ros_env

    require_ros()
    procs = Procs(ros_env(118, tmp_path), tmp_path / "logs")
    try:
        evolver = procs.node("evolver", "evolver", output_dir=str(tmp_path / "run"), tasks="reach-v3",
                             search="ars", pop_per_task=2, learner="td3")
        assert evolver.wait(timeout=120) == 2, procs.log("evolver")
    finally:
        procs.stop_all()
    assert "runs in the runner" in procs.log("evolver") and not (tmp_path / "run").exists()
