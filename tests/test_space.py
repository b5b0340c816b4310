import json

import numpy as np
import pytest

from amfea_ros.core import MT10, MT50, UnifiedSpace, architecture
from amfea_ros.core.tasks import COMPLEXITY, parse_hidden, resolve_tasks


def layer_params(arch):
    return [arch[i + 1] * arch[i] + arch[i + 1] for i in range(len(arch) - 1)]


def test_table_a1_covers_mt50_and_table_i_sizes():
    assert len(COMPLEXITY) == 50 and set(MT10) <= set(MT50)
    assert architecture("reach-v3") == (39, 256, 128, 128, 4)
    assert architecture("button-press-topdown") == (39, 256, 128, 128, 128, 4)
    assert architecture("door-open-v3") == (39, 256, 128, 128, 128, 128, 4)
    with pytest.raises(ValueError, match="unknown Metaworld task"):
        architecture("fly-to-moon")
    assert resolve_tasks("reach,reach-v3,push") == ["reach-v3", "reach-v3", "push-v3"]


def test_hidden_layers_give_every_task_the_same_widths_and_bad_ones_are_refused():
    from amfea_ros.settings import Settings

    assert architecture("door-open-v3", parse_hidden("32")) == (39, 32, 4)
    assert architecture("door-open-v3", parse_hidden("none")) == (39, 4)  # a linear policy
    assert Settings().space.hidden is None and Settings().updated(hidden_layers="64,64").space.hidden == (64, 64)
    for bad in ("64,x", "0", ",", "5000", ",".join(["8"] * 15)):
        with pytest.raises(ValueError, match="hidden_layers"):
            Settings().updated(hidden_layers=bad)


@pytest.mark.parametrize("hidden, frame, arch", [("16,8", "world", (39, 16, 8, 4)), ("none", "relative", (39, 4))])
def test_a_run_with_small_hidden_layers_is_judged_again_from_its_folder(tmp_path, capsys, hidden, frame, arch):
    """Networks other than Table I's (a linear policy on the relative input frame too): the policy files carry the
    architecture and a re-judgement from the folder gives the summary's numbers."""
    from amfea_ros.evaluate import main as evaluate
    from amfea_ros.orchestration.policyfile import load_policies
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    out = tmp_path / "run"
    run(Settings.from_flat(dict(tasks="reach-v3,door-open-v3", hidden_layers=hidden, input_frame=frame,
                                pop_per_task=4, generations=2, steps=20, workers=0, held_out_episodes=2,
                                output_dir=str(out))))
    policies = load_policies(out).policies
    assert [tuple(p.architecture) for p in policies] == [arch, arch]
    summary = json.loads((out / "summary.json").read_text())
    capsys.readouterr()
    assert evaluate([str(out), "--json", "--workers", "0"]) == 0
    judged = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert judged["held_out_success_per_task"] == summary["held_out_success_per_task"]


@pytest.mark.parametrize("shared", [0, 2, 4, 6])
def test_dimension_is_eq3(shared):
    archs = [architecture(t) for t in MT10]
    space = UnifiedSpace(archs, shared_layers=shared)
    shared_term = sum(max(layer_params(a)[i] for a in archs if len(a) - 1 > i) for i in range(shared))
    specific_term = sum(sum(layer_params(a)[shared:]) for a in archs)
    assert space.dim == shared_term + specific_term
    assert space.shared_dim == shared_term


def test_round_trip_heterogeneous_depths(hetero_space):
    rng = np.random.default_rng(0)
    genotype = rng.uniform(0, 1, hetero_space.dim)
    for k in range(hetero_space.num_tasks):
        layers = hetero_space.decode(genotype, k, np.float64)
        assert [w.shape for w, _ in layers] == hetero_space.layer_shapes(k)
        again = hetero_space.encode(layers, k, genotype)
        np.testing.assert_allclose(again, genotype, rtol=0, atol=1e-12)
        # Encoding fresh random layers and decoding gives them back.
        new = [(rng.uniform(-1, 1, w.shape), rng.uniform(-1, 1, b.shape)) for w, b in layers]
        back = hetero_space.decode(hetero_space.encode(new, k, genotype), k, np.float64)
        for (w0, b0), (w1, b1) in zip(new, back):
            np.testing.assert_allclose(w1, w0, atol=1e-12)
            np.testing.assert_allclose(b1, b0, atol=1e-12)


def test_shared_slots_overlap_with_neuron_alignment(hetero_space):
    """Layer l < phi_sh of every task reads the same slot; neuron (i, j) of a smaller layer is gene (i, j) of it."""
    genotype = np.random.default_rng(1).uniform(0, 1, hetero_space.dim)
    decoded = [hetero_space.decode(genotype, k, np.float64) for k in range(3)]
    params = hetero_space.genes_to_params(genotype)
    for layer, slot in enumerate(hetero_space.shared_slots):
        block = params[slot.start : slot.bias_start].reshape(slot.rows, slot.cols)
        bias = params[slot.bias_start : slot.stop]
        users = [k for k in range(3) if hetero_space.depths[k] > layer]
        assert len(users) >= 2
        for k in users:
            w, b = decoded[k][layer]
            np.testing.assert_allclose(w, block[: w.shape[0], : w.shape[1]], atol=1e-12)
            np.testing.assert_allclose(b, bias[: b.shape[0]], atol=1e-12)
    # Weights and biases are separate regions: changing a bias gene never changes a decoded weight.
    slot = hetero_space.shared_slots[0]
    g2 = genotype.copy()
    g2[slot.bias_start : slot.stop] = 0.0
    for k in range(3):
        np.testing.assert_array_equal(hetero_space.decode(g2, k)[0][0], hetero_space.decode(genotype, k)[0][0])


def test_task_specific_regions_are_disjoint(hetero_space):
    owners = np.zeros(hetero_space.dim, dtype=int)
    for k in range(3):
        for slot in hetero_space.task_slots[k][hetero_space.shared_layers :]:
            owners[slot.start : slot.stop] += 1
    assert owners[: hetero_space.shared_dim].sum() == 0
    assert np.all(owners[hetero_space.shared_dim :] == 1)


def test_bad_inputs_are_rejected(hetero_space):
    with pytest.raises(ValueError, match="shared_layers"):
        UnifiedSpace([(3, 2)], shared_layers=2)
    with pytest.raises(ValueError, match="parameters"):
        hetero_space.split_flat(np.zeros(3), 0)
    with pytest.raises(ValueError, match="layers"):
        hetero_space.encode([], 0)


def test_an_input_normaliser_is_folded_into_the_first_layer_and_survives_a_checkpoint(tmp_path):
    """With ``(shift, scale)`` for a task, the decoded network on a raw observation acts as the plain decoded
    network on the normalised one; encode takes the fold out again; the engine's checkpoint keeps the normalisers."""
    from amfea_ros.core import AMFEA, AMFEAConfig, load_engine
    from amfea_ros.policy.mlp import MLPPolicy

    archs = [(5, 7, 3), (5, 4, 4, 2)]
    rng = np.random.default_rng(3)
    norm = (rng.normal(size=5), rng.uniform(0.05, 2.0, size=5))
    plain = UnifiedSpace(archs)
    folded = UnifiedSpace(archs, input_normalisers=[norm, None])
    genes = rng.uniform(0.0, 1.0, plain.dim)
    x = rng.normal(size=(6, 5))
    for task in (0, 1):
        raw = MLPPolicy(archs[task], folded.decode_flat(genes, task, np.float64), dtype=np.float64)
        ref = MLPPolicy(archs[task], plain.decode_flat(genes, task, np.float64), dtype=np.float64)
        seen = (x - norm[0]) / norm[1] if task == 0 else x
        np.testing.assert_allclose(raw(x), ref(seen), rtol=1e-9, atol=1e-9)
        again = folded.encode(folded.decode(genes, task, np.float64), task, genes)
        np.testing.assert_allclose(again, genes, rtol=0, atol=1e-12)
    assert not np.allclose(folded.decode_flat(genes, 0), plain.decode_flat(genes, 0))
    with pytest.raises(ValueError, match="positive scales"):
        UnifiedSpace(archs, input_normalisers=[(norm[0], -norm[1]), None])
    with pytest.raises(ValueError, match="two vectors of 5"):
        UnifiedSpace(archs, input_normalisers=[(norm[0][:4], norm[1][:4]), None])
    engine = AMFEA(folded, AMFEAConfig(pop_per_task=4, generations=1), seed=0)
    loaded = load_engine(engine.save(tmp_path / "ckpt"))
    assert "input_normalisers" in folded.describe() and "input_normalisers" not in plain.describe()
    np.testing.assert_array_equal(loaded.space.decode_flat(genes, 0), folded.decode_flat(genes, 0))


def test_an_input_frame_is_folded_in_before_the_normaliser_and_survives_a_checkpoint(tmp_path):
    """With a matrix ``T`` (and a normaliser of ``T x``) for a task, the decoded network on a raw observation acts as
    the plain decoded network on ``(T x - shift) / scale``; encode takes both out again; a singular or misshapen
    frame is refused; the checkpoint keeps the frames."""
    from amfea_ros.core import AMFEA, AMFEAConfig, load_engine
    from amfea_ros.policy.mlp import MLPPolicy

    archs = [(5, 7, 3), (5, 4, 4, 2)]
    rng = np.random.default_rng(4)
    frame = np.eye(5) + np.triu(rng.normal(size=(5, 5)), 1)
    norm = (rng.normal(size=5), rng.uniform(0.05, 2.0, size=5))
    plain = UnifiedSpace(archs)
    folded = UnifiedSpace(archs, input_normalisers=[norm, None], input_frames=[frame, frame])
    genes = rng.uniform(0.0, 1.0, plain.dim)
    x = rng.normal(size=(6, 5))
    for task, seen in ((0, (x @ frame.T - norm[0]) / norm[1]), (1, x @ frame.T)):
        raw = MLPPolicy(archs[task], folded.decode_flat(genes, task, np.float64), dtype=np.float64)
        ref = MLPPolicy(archs[task], plain.decode_flat(genes, task, np.float64), dtype=np.float64)
        np.testing.assert_allclose(raw(x), ref(seen), rtol=1e-9, atol=1e-9)
        again = folded.encode(folded.decode(genes, task, np.float64), task, genes)
        np.testing.assert_allclose(again, genes, rtol=0, atol=1e-12)
        assert not np.allclose(folded.decode_flat(genes, task), plain.decode_flat(genes, task))
    singular = frame.copy()
    singular[1] = singular[0]
    with pytest.raises(ValueError, match="invertible"):
        UnifiedSpace(archs, input_frames=[singular, None])
    with pytest.raises(ValueError, match="5 x 5 matrix"):
        UnifiedSpace(archs, input_frames=[frame[:4], None])
    with pytest.raises(ValueError, match="2 tasks"):
        UnifiedSpace(archs, input_frames=[frame])
    loaded = load_engine(AMFEA(folded, AMFEAConfig(pop_per_task=4, generations=1), seed=0).save(tmp_path / "ckpt"))
    assert "input_frames" in folded.describe() and "input_frames" not in plain.describe()
    for task in (0, 1):
        np.testing.assert_array_equal(loaded.space.decode_flat(genes, task), folded.decode_flat(genes, task))


def test_the_policy_ceiling_judges_a_genotype_of_the_suites_own_space():
    """benchmarks.policy_ceiling fits a network in its space's coordinates (input frame and normaliser taken out,
    weights inside the gene box) and judges it as a genotype of that space: the decoded policy on raw observations
    acts as the network does on their transformed inputs."""
    from benchmarks.policy_ceiling import CLASSES, SpaceClass

    rng = np.random.default_rng(3)
    for name, hidden in (("linear", ()), ("tanh_32", (32,))):
        cls = SpaceClass("reach-v3", CLASSES[name], 30)
        sizes = (39, *hidden, 4)
        layers = [(rng.uniform(-1, 1, (b, a)), rng.uniform(-1, 1, b)) for a, b in zip(sizes[:-1], sizes[1:])]
        policy, genotype = cls.policy(layers)
        lo, hi = cls.space.gene_bounds
        assert np.all((genotype >= lo) & (genotype <= hi))
        obs = rng.normal(0, 0.3, (5, 39))
        for x, z in zip(obs, cls.inputs(obs)):
            for w, b in layers:
                z = w @ z + b
                z = np.tanh(z) if cls.activation == "tanh" else z
            expected = z if cls.activation == "tanh" else np.clip(z, -1, 1)
            np.testing.assert_allclose(policy(x), expected, atol=1e-4)
