"""Phase-structured policies (``activation phase``): the gated waypoint controller's arithmetic, its gates, the
settings and consumers that refuse it where it cannot work, and a run whose policy files judge and serve it."""

import json

import numpy as np
import pytest

from amfea_ros.learn.guide import check_learner
from amfea_ros.orchestration.policyfile import load_policies, policy_problem
from amfea_ros.policy import PhasePolicy, make_policy
from amfea_ros.policy.phase import GAIN_MAX, GAIN_MIN, OFFSET, PHASES
from amfea_ros.policy.torch_export import to_torch
from amfea_ros.settings import Settings


def observation(hand, grip, obj, goal):
    obs = np.zeros(39)
    obs[0:3], obs[3], obs[4:7], obs[36:39] = hand, grip, obj, goal
    return obs


def controller(rows: dict[int, dict], bias=None) -> np.ndarray:
    """Parameters of a controller: per phase row, the named columns' values (the rest 0)."""
    w = np.zeros((PHASES, 39))
    for p, cols in rows.items():
        w[p, 0:5] = cols.get("gate", np.zeros(5))
        w[p, 5], w[p, 6:9] = cols.get("blend", 0.0), cols.get("offset", np.zeros(3))
        w[p, 9], w[p, 10] = cols.get("gain", 0.0), cols.get("grip", 0.0)
        w[p, 11:] = 7.0  # columns the controller never reads
    return np.concatenate([w.ravel(), np.zeros(PHASES) if bias is None else bias])


def test_one_phase_steers_the_hand_to_its_waypoint_with_its_gain_and_gripper():
    obs = observation(hand=[0.0, 0.6, 0.2], grip=1.0, obj=[0.1, 0.6, 0.02], goal=[0.1, 0.8, 0.02])
    params = controller({0: {"blend": 1.0, "offset": [0.0, 0.0, 0.5], "gain": -1.0, "grip": -0.5}})
    act = make_policy((39, 4), params, "phase", np.float64)(obs)
    waypoint = np.array([0.1, 0.8, 0.02]) + np.array([0.0, 0.0, 0.5 * OFFSET])  # the goal, lifted by the offset
    np.testing.assert_allclose(act[:3], np.clip(GAIN_MIN * (waypoint - obs[0:3]), -1, 1))
    assert act[3] == -0.5
    params = controller({0: {"blend": -1.0, "gain": 1.0, "grip": 2.0}})  # out of the box: read clipped to it
    act = make_policy((39, 4), params, "phase", np.float64)(obs)
    np.testing.assert_allclose(act, [1.0, 0.0, -1.0, 1.0])  # GAIN_MAX x (object - hand), clipped
    params = controller({0: {"blend": 0.0, "gain": 0.0, "grip": 0.25}})  # halfway, the middle gain
    act = make_policy((39, 4), params, "phase", np.float64)(obs)
    np.testing.assert_allclose(act[:3], np.clip((GAIN_MIN + GAIN_MAX) / 2 * (np.array([0.1, 0.7, 0.02]) - obs[0:3]),
                                                -1, 1))
    assert act[3] == 0.25


def test_the_gates_read_the_five_distances_in_their_order():
    hand, obj, goal = np.array([0.03, 0.6, 0.15]), np.array([0.0, 0.64, 0.02]), np.array([0.1, 0.8, 0.3])
    obs = observation(hand, 0.7, obj, goal)
    expected = [10 * 0.05, 10 * 0.13, 10 * np.linalg.norm(goal - obj), 10 * np.linalg.norm(goal - hand), 0.7]
    policy = make_policy((39, 4), controller({}), "phase", np.float64)
    np.testing.assert_allclose(policy.features(obs[None])[0], expected)
    for i in range(5):  # feature i alone (weight 1/4: the biases lie in [-1, 1]) against thresholds just under
        for bias, phase in ((-expected[i] / 4 + 0.01, 0), (-expected[i] / 4 - 0.01, 1)):  # and just over its value
            gates = controller({0: {"gate": np.eye(5)[i] / 4}}, bias=np.array([bias, 0.0, -1.0, -1.0]))
            assert make_policy((39, 4), gates, "phase", np.float64).phase(obs[None])[0] == phase, (i, bias)


def test_the_gates_choose_the_phase_from_distances_and_a_batch_reads_as_rows():
    # phase 0 while the hand is far from the object horizontally, phase 1 (close the gripper, carry to the goal)
    # once it is within 2 cm: gate 0 = feature 0 (decimetres), gate 1 = 0.2
    params = controller({0: {"gate": [1, 0, 0, 0, 0], "grip": -1.0}, 1: {"blend": 1.0, "grip": 1.0}},
                        bias=np.array([0.0, 0.2, -1.0, -1.0]))
    policy = make_policy((39, 4), params, "phase")
    assert isinstance(policy, PhasePolicy)
    far = observation([0.0, 0.6, 0.2], 1.0, [0.1, 0.6, 0.02], [0.1, 0.8, 0.1])
    near = observation([0.095, 0.6, 0.05], 0.2, [0.1, 0.6, 0.02], [0.1, 0.8, 0.1])
    batch = np.stack([far, near, far])
    np.testing.assert_array_equal(policy.phase(batch), [0, 1, 0])
    acts = policy(batch)
    assert acts[0, 3] == -1.0 and acts[1, 3] == 1.0
    np.testing.assert_array_equal(acts[1], policy(near))  # a row of a batch is the observation alone
    assert acts[1, 1] > 0 and acts[0, 0] > 0  # carrying toward the goal (+y); reaching toward the object (+x)


@pytest.mark.parametrize("wrong", [{"hidden_layers": ""}, {"hidden_layers": "64,64"}, {"obs_norm": "rollout"},
                                   {"input_frame": "relative"}])
def test_the_settings_that_would_change_what_the_genes_mean_are_refused(wrong):
    needs = "needs hidden_layers none, obs_norm none and input_frame world"
    with pytest.raises(ValueError, match=f"{needs}.*{[*wrong][0]}"):
        Settings.from_flat({"activation": "phase", "hidden_layers": "none", **wrong})
    assert Settings.from_flat({"activation": "phase", "hidden_layers": " none"}).space.activation == "phase"


def test_the_consumers_that_cannot_take_it_refuse_it():
    ok = Settings.from_flat({"activation": "phase", "hidden_layers": "none", "search": "ars", "learner": "td3"})
    with pytest.raises(ValueError, match="cannot be phase-structured"):
        check_learner(ok)
    params = controller({})
    assert policy_problem("push-v3", (39, 4), params, "phase") is None
    assert policy_problem("push-v3", (39, 8, 4), np.zeros(39 * 8 + 8 + 36), "phase")[0] == "bad_architecture"
    with pytest.raises(ValueError, match="architecture"):
        make_policy((39, 8, 4), np.zeros(39 * 8 + 8 + 36), "phase")
    with pytest.raises(ValueError, match="no torch export"):
        to_torch((39, 4), params, "phase")
    policy = make_policy((39, 4), params, "phase")
    for shape in ((78,), (39, 40), (2, 3, 39)):
        with pytest.raises(ValueError, match="observations of 39 inputs"):
            policy(np.zeros(shape))
    assert policy(np.zeros(39)).dtype == np.float32 and policy(np.zeros((3, 39))).shape == (3, 4)


def test_a_phase_run_writes_policies_that_metaworlds_evaluation_judges_as_the_run_did(tmp_path):
    import amfea_ros.runner as runner
    from amfea_ros.evaluate import judge

    flat = dict(tasks="reach-v3,push-v3", search="ars", activation="phase", hidden_layers="none",
                init_weight_scale=0.1, pop_per_task=2, es_directions=2, es_migrants=1, steps=40, goals="random",
                workers=0, held_out_episodes=2, held_out_every=0, generations=3, fitness="progress",
                output_dir=str(tmp_path / "run"))
    runner.run(Settings.from_flat(flat))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["complete"] and summary["generations"] == 3
    served = load_policies(tmp_path / "run" / "best")
    assert [p.activation for p in served.policies] == ["phase", "phase"]
    obs = np.random.default_rng(0).uniform(-0.3, 0.8, (6, 39))
    for p in served.policies:
        policy = p.policy()
        assert isinstance(policy, PhasePolicy) and policy(obs).shape == (6, 4)
    judged = judge(served, seed=served.held_out_defaults()[0], episodes=2, workers=0)
    assert judged["held_out_success_per_task"] == summary["held_out_success_per_task"]


def test_one_observation_is_its_row_of_a_batch_to_the_bit():
    rng, mixed = np.random.default_rng(4), 0
    for _ in range(20):
        policy = make_policy((39, 4), rng.uniform(-1.2, 1.2, 160), "phase")
        obs = rng.uniform(-0.5, 1.0, (100, 39))
        np.testing.assert_array_equal(policy(obs), np.stack([policy(row) for row in obs]))
        mixed += len(set(policy.phase(obs).tolist())) > 1
    assert mixed >= 10  # most policies' rows take more than one phase: the gates were compared, not one phase's
