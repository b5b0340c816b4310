import json

import numpy as np
import pytest
from helpers import drive, quadratic_fitness

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace, load_engine
from amfea_ros.core.population import elitist_selection, factorial_ranks, scalar_fitness
from amfea_ros.core.rmp import initial_rmp, update_rmp, update_rmp_reference, valid_layers


def test_initial_rmp_structure():
    rmp = initial_rmp([3, 4, 2], 4, 0.8)
    assert rmp.shape == (3, 3, 4)
    assert np.all(rmp[0, 0, :3] == 1.0) and np.all(rmp[1, 1, :4] == 1.0)
    assert np.all(rmp[0, 1, :3] == 0.8) and rmp[0, 1, 3] == 0.0  # task 0 has no 4th layer
    assert np.all(rmp[2, :, 2:] == 0.0) and np.all(rmp[:, 2, 2:] == 0.0)


def test_eq5_hand_computed_case():
    valid = valid_layers([2, 2, 2], 2)
    rmp = initial_rmp([2, 2, 2], 2, 0.8)
    improved = np.zeros((3, 3, 2), dtype=int)
    worsened = np.zeros_like(improved)
    improved[0, 1, 0] = 2  # two offspring of task 0 improved with a task-1 mate on layer 0
    worsened[1, 0, 0] = 5  # five offspring of task 1 got worse with a task-0 mate on layer 0
    worsened[0, 2, 1] = 3
    improved[2, 0, 1] = 1
    worsened[1, 2, 0] = 70
    new = update_rmp(rmp, improved, worsened, valid, alpha=0.01, beta=0.10, rmp_min=0.15, rmp_max=0.95)
    assert new[0, 1, 0] == pytest.approx(0.8 - 0.01 * 5 + 0.10 * 2)  # 0.95 -> exactly the upper clip
    assert new[0, 1, 0] == pytest.approx(0.95)
    assert new[0, 2, 1] == pytest.approx(0.8 - 0.03 + 0.10)
    assert new[1, 2, 0] == pytest.approx(0.15)  # 0.8 - 0.70 = 0.10, clipped to rmp_min
    assert new[0, 1, 1] == pytest.approx(0.8)  # untouched
    np.testing.assert_array_equal(new, np.swapaxes(new, 0, 1))
    assert np.all(new[[0, 1, 2], [0, 1, 2]] == 1.0)


def test_rmp_invariants_over_a_run():
    space = UnifiedSpace([(3, 4, 4, 2), (3, 4, 2), (3, 4, 4, 4, 2)], shared_layers=3)
    rng = np.random.default_rng(0)
    targets = [rng.uniform(-0.3, 0.3, space.task_param_count(k)) for k in range(3)]
    eng = AMFEA(space, AMFEAConfig(pop_per_task=8, generations=25), seed=0)
    records = drive(eng, quadratic_fitness(targets))
    depths = space.depths
    for rec in records:
        rmp = np.array(rec["rmp"])
        for k in range(3):
            assert np.all(rmp[k, k, : depths[k]] == 1.0)
            for k2 in range(3):
                beyond = slice(min(depths[k], depths[k2]), None)
                assert np.all(rmp[k, k2, beyond] == 0.0)
                if k2 != k:
                    inside = rmp[k, k2, : min(depths[k], depths[k2])]
                    assert np.all((inside >= 0.15) & (inside <= 0.95)) or rec["generation"] == 0
    assert np.sum(records[-1]["crossovers"]) > 0


def test_factorial_rank_and_scalar_fitness():
    skill = np.array([0, 0, 1, 1, 1])
    fit = np.array([1.0, 3.0, 5.0, 5.0, -1.0])
    ids = np.array([10, 11, 12, 13, 14])
    np.testing.assert_array_equal(factorial_ranks(skill, fit, ids), [2, 1, 1, 2, 3])
    np.testing.assert_allclose(scalar_fitness(skill, fit, ids), [0.5, 1, 1, 0.5, 1 / 3])


def test_selection_keeps_pk_per_task_and_each_best():
    rng = np.random.default_rng(0)
    skill = rng.integers(0, 3, 60)
    skill[:15] = [0] * 5 + [1] * 5 + [2] * 5
    fit = rng.normal(size=60)
    ids = np.arange(60)
    keep = elitist_selection(skill, fit, ids, [5, 5, 5])
    assert keep.size == 15
    for k in range(3):
        members = np.flatnonzero(skill == k)
        kept = keep[skill[keep] == k]
        assert kept.size == 5
        assert members[np.argmax(fit[members])] in kept
        assert fit[kept].min() >= np.sort(fit[members])[-5]


def test_engine_never_loses_a_task_best():
    space = UnifiedSpace([(3, 4, 2)] * 3)
    rng = np.random.default_rng(1)
    targets = [rng.uniform(-0.5, 0.5, space.task_param_count(0)) for _ in range(3)]
    eng = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=15), seed=1)
    records = drive(eng, quadratic_fitness(targets))
    best = np.array([r["best_fitness"] for r in records])
    assert np.all(np.diff(best, axis=0) >= 0)
    assert np.all(np.bincount(eng.population.skill) == 6)


def test_improved_selection_ranks_success_first_and_passes_over_clones():
    from amfea_ros.core.population import elitist_selection

    skill = np.zeros(6, dtype=np.int64)
    fitness = np.array([100.0, 100.0, 100.0, 50.0, 40.0, 30.0])
    success = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    ids = np.arange(6)
    paper = elitist_selection(skill, fitness, ids, [3])
    assert paper.tolist() == [0, 1, 2]  # three clones of the best return
    improved = elitist_selection(skill, fitness, ids, [3], success=success, distinct=True)
    assert improved.tolist() == [5, 0, 3]  # the successful one first, then one clone, then the next distinct
    assert elitist_selection(skill, fitness, ids, [5], distinct=True).tolist() == [0, 3, 4, 5, 1]  # clones fill up


def test_clearing_passes_over_near_copies_of_a_better_candidate_on_its_own_tasks_genes():
    from amfea_ros.core.population import Clearing

    skill = np.array([0, 0, 0, 0, 1, 1])
    fitness = np.array([10.0, 9.0, 8.0, 7.0, 5.0, 4.0])
    ids = np.arange(6)
    genes = np.zeros((6, 4), dtype=np.float32)
    genes[1, 0] = 0.01  # task 0 decodes genes 0-1: candidate 1 is 0.01 / sqrt(2) from the best
    genes[2, 1] = 0.5  # candidate 2 lies 0.5 / sqrt(2) from both
    genes[3, 2] = 9.0  # candidate 3 differs from the best only on a gene task 0 does not decode: a copy
    genes[5, 3] = 0.3  # task 1 decodes genes 2-3
    task_genes = [np.array([0, 1]), np.array([2, 3])]
    blocks = (genes[:2], genes[2:])  # P and Q: candidate j is row j of their concatenation
    clearing = Clearing(blocks, task_genes, radius=0.05)
    assert elitist_selection(skill, fitness, ids, [2, 2], clearing=clearing).tolist() == [0, 2, 4, 5]
    # the passed-over fill places that would stay empty, in rank order
    assert elitist_selection(skill, fitness, ids, [4, 2], clearing=clearing).tolist() == [0, 2, 1, 3, 4, 5]
    # a radius below the distance from candidate 1 to the best is the paper's selection for two places
    tight = Clearing(blocks, task_genes, radius=1e-3)
    assert (elitist_selection(skill, fitness, ids, [2, 2], clearing=tight).tolist()
            == elitist_selection(skill, fitness, ids, [2, 2]).tolist() == [0, 1, 4, 5])
    # a radius around the best covering all of task 0: the best, then the others in rank order
    wide = Clearing(blocks, task_genes, radius=0.4)
    assert elitist_selection(skill, fitness, ids, [2, 2], clearing=wide).tolist() == [0, 1, 4, 5]
    assert Clearing(blocks, task_genes, radius=0.4).passed(np.array([0, 1, 2, 3]), 0,
                                                           np.zeros(4, dtype=bool)).tolist() == [0, 1, 1, 1]


def test_clearing_compares_with_the_kept_only_and_passes_over_clones_with_the_cleared():
    from amfea_ros.core.population import Clearing

    skill = np.zeros(5, dtype=np.int64)
    fitness = np.array([10.0, 9.0, 8.0, 8.0, 7.0])
    ids = np.arange(5)
    genes = np.zeros((5, 1), dtype=np.float32)
    genes[1, 0] = 0.3  # near the best: passed over
    genes[2, 0] = 0.6  # near candidate 1 (passed over) but not the best: kept
    genes[3, 0] = 1.5  # far from every better one: kept, unless passed over as a clone by fitness of candidate 2
    genes[4, 0] = 1.8  # near candidate 3 only: passed over where 3 is kept, kept where 3 is a passed-over clone
    clearing = Clearing((genes,), [np.array([0])], radius=0.4)
    assert elitist_selection(skill, fitness, ids, [3], clearing=clearing).tolist() == [0, 2, 3]
    assert elitist_selection(skill, fitness, ids, [5], clearing=clearing).tolist() == [0, 2, 3, 1, 4]
    # with the improved variant's clone removal: the clone and the cleared fill the empty places, in rank order
    assert elitist_selection(skill, fitness, ids, [5], distinct=True, clearing=clearing).tolist() == [0, 2, 4, 1, 3]


def test_an_engine_with_clearing_keeps_its_tasks_spread_and_resumes_exactly(tmp_path):
    space = UnifiedSpace([(3, 4, 2)] * 3)
    rng = np.random.default_rng(1)
    targets = [rng.uniform(-0.5, 0.5, space.task_param_count(0)) for _ in range(3)]

    def spread(eng):
        genes = eng.population.genes
        return min(np.sqrt(((genes[a] - genes[b]) ** 2).mean())
                   for k in range(3) for a in eng.population.members(k) for b in eng.population.members(k) if a < b)

    plain = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=25), seed=3)
    drive(plain, quadratic_fitness(targets))
    cleared = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=25, clearing_radius=0.05), seed=3)
    drive(cleared, quadratic_fitness(targets), stop_after=12)
    cleared = load_engine(cleared.save(tmp_path / "ckpt"))
    drive(cleared, quadratic_fitness(targets))
    straight = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=25, clearing_radius=0.05), seed=3)
    drive(straight, quadratic_fitness(targets))
    np.testing.assert_array_equal(cleared.population.genes, straight.population.genes)
    assert np.all(np.bincount(cleared.population.skill) == 6)
    assert spread(plain) < 0.05 <= spread(cleared)  # plain selection keeps near-copies; clearing, none at 25
    # a checkpoint written before clearing existed (its meta in the .json only) loads with the paper's selection
    from amfea_ros.core.state import META_KEY

    saved = load_engine(tmp_path / "ckpt").population.genes
    meta = json.loads((tmp_path / "ckpt.json").read_text())
    assert meta["config"].pop("clearing_radius") == 0.05
    with np.load(tmp_path / "ckpt.npz") as data:
        arrays = {name: data[name] for name in data.files if name != META_KEY}
    np.savez(tmp_path / "ckpt.npz", **arrays)
    (tmp_path / "ckpt.json").write_text(json.dumps(meta))
    old = load_engine(tmp_path / "ckpt")
    assert old.config.clearing_radius == 0.0
    np.testing.assert_array_equal(old.population.genes, saved)


def _worked_case():
    """K = 2, depths 4 and 6, rmp 0.8: one child of task 0 improved with a task-1 mate on layer 0; three children
    of task 1 got worse with a task-0 mate on layer 0; twenty of task 0 got worse with a task-1 mate on layer 2."""
    from amfea_ros.core.generation import Transfers

    rows = [(0, 1, 0, +1.0)] + [(1, 0, 0, -1.0)] * 3 + [(0, 1, 2, -1.0)] * 20
    mask = np.zeros((len(rows), 6), dtype=bool)
    mask[np.arange(len(rows)), [r[2] for r in rows]] = True
    transfers = Transfers(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), mask,
                          np.array([r[3] for r in rows]))
    return initial_rmp([4, 6], 6, 0.8), valid_layers([4, 6], 6), transfers


@pytest.mark.parametrize("form, r01, r10", [
    ("symmetric", (0.87, 0.80, 0.60, 0.80, 0, 0), (0.87, 0.80, 0.60, 0.80, 0, 0)),
    ("reference", (0.90, 0.80, 0.60, 0.80, 0, 0), (0.77, 0.80, 0.80, 0.80, 0, 0)),
])
def test_rmp_update_forms_on_the_worked_case(form, r01, r10):
    from amfea_ros.core.variants import Adaptive

    rmp, valid, transfers = _worked_case()
    new = Adaptive().update_rmp(rmp, transfers, valid, AMFEAConfig(rmp_update=form))
    np.testing.assert_allclose(new[0, 1], r01, atol=1e-12)
    np.testing.assert_allclose(new[1, 0], r10, atol=1e-12)
    assert np.all(new[[0, 1], [0, 1]][:, :4] == 1.0)


def test_reference_update_clips_after_every_child_and_counts_a_tie_as_worse():
    valid = valid_layers([2, 2], 2)
    rmp = initial_rmp([2, 2], 2, 0.9)
    mask = np.array([[True, False]] * 3 + [[False, True]])
    # up (0.9 -> 1.0 -> clipped 0.95), down (0.94), up (1.04 -> 0.95); then a tie on layer 1: 0.9 - 0.01
    better = np.array([True, False, True, False])
    new = update_rmp_reference(rmp, np.zeros(4, dtype=int), np.ones(4, dtype=int), mask, better, valid,
                               alpha=0.01, beta=0.10, rmp_min=0.15, rmp_max=0.95)
    assert new[0, 1, 0] == pytest.approx(0.95) and new[0, 1, 1] == pytest.approx(0.89)
    np.testing.assert_array_equal(new[1, 0], rmp[1, 0])  # directional: the other entry is untouched
    # The same counts summed before one clip (the symmetric form) end elsewhere: 0.9 + 0.2 - 0.01 -> 0.95 and a tie
    # is ignored.
    sym = update_rmp(rmp, np.array([[[0, 0], [2, 0]], [[0, 0], [0, 0]]]), np.array([[[0, 0], [1, 0]], [[0, 0],
                     [0, 0]]]), valid, alpha=0.01, beta=0.10, rmp_min=0.15, rmp_max=0.95)
    assert sym[0, 1, 1] == pytest.approx(0.9)


@pytest.mark.parametrize("form", ["symmetric", "reference"])
def test_rmp_update_forms_keep_the_invariants_over_a_run(form):
    space = UnifiedSpace([(3, 4, 4, 2), (3, 4, 2), (3, 4, 4, 4, 2)], shared_layers=3)
    rng = np.random.default_rng(0)
    targets = [rng.uniform(-0.3, 0.3, space.task_param_count(k)) for k in range(3)]
    eng = AMFEA(space, AMFEAConfig(pop_per_task=8, generations=6, rmp_update=form), seed=2)
    records = drive(eng, quadratic_fitness(targets))
    rmp = np.array(records[-1]["rmp"])
    assert np.all(rmp[[0, 1, 2], [0, 1, 2], :2] == 1.0)
    off = valid_layers([3, 2, 4], 3) & ~np.eye(3, dtype=bool)[:, :, None]
    assert np.all((rmp[off] >= 0.15) & (rmp[off] <= 0.95))
    assert np.all(rmp[~valid_layers([3, 2, 4], 3)] == 0.0)
    assert (form == "symmetric") == np.array_equal(rmp, np.swapaxes(rmp, 0, 1))
