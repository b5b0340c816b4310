import numpy as np
import pytest

from amfea_ros.core import AMFEA, AMFEAConfig
from amfea_ros.core.operators import polynomial_mutation, sbx


@pytest.mark.parametrize("variant", ["authors", "independent", "textbook"])
def test_sbx_children_in_bounds_and_centred(variant):
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (200, 50)).astype(np.float32)
    b = rng.uniform(0, 1, (200, 50)).astype(np.float32)
    ca, cb = sbx(rng, a, b, eta=2.0, bounds=(0.0, 1.0), variant=variant)
    assert ca.shape == a.shape and ca.min() >= 0 and cb.max() <= 1
    # Children are spread around the parents' midpoint; unclipped genes keep the pair mean on average.
    mean_shift = np.mean((ca + cb) / 2 - (a + b) / 2)
    assert abs(mean_shift) < 0.01
    if variant == "textbook":
        untouched = (ca == a) & (cb == b)
        swapped_or_crossed = ~untouched
        assert 0.4 < untouched.mean() < 0.6  # each gene crossed with probability 0.5
        assert swapped_or_crossed.any()
    else:
        assert np.mean(ca == a) < 0.01  # every gene is blended


def test_sbx_authors_children_are_symmetric_about_the_parents_mean():
    """The authors' operator draws one spread per gene for both children: c1 + c2 = p1 + p2 wherever no child was
    clipped; the independent form does not keep that."""
    rng = np.random.default_rng(1)
    a = rng.uniform(0.3, 0.7, (300, 40)).astype(np.float32)
    b = rng.uniform(0.3, 0.7, (300, 40)).astype(np.float32)
    ca, cb = sbx(rng, a, b, eta=2.0, bounds=(-10.0, 10.0), variant="authors")
    assert np.all((ca > -10) & (ca < 10) & (cb > -10) & (cb < 10))  # nothing clipped
    np.testing.assert_allclose(ca + cb, a + b, atol=1e-5)
    assert np.mean(ca == a) < 0.01 and np.mean(ca == b) < 0.01  # and every gene was blended
    ia, ib = sbx(rng, a, b, eta=2.0, bounds=(-10.0, 10.0), variant="independent")
    assert np.max(np.abs(ia + ib - a - b)) > 0.05


def test_polynomial_mutation_rate_and_bounds():
    rng = np.random.default_rng(0)
    x = np.full(100_000, 0.5, dtype=np.float32)
    y = polynomial_mutation(rng, x, eta=5.0, prob=1e-3, bounds=(0.0, 1.0))
    changed = np.count_nonzero(y != x)
    assert 60 < changed < 140  # binomial(1e5, 1e-3): mean 100
    assert y.min() >= 0 and y.max() <= 1
    assert np.array_equal(x, np.full(100_000, 0.5, dtype=np.float32))  # input untouched


def make_engine(hetero_space, **kw):
    cfg = AMFEAConfig(pop_per_task=10, generations=5, **kw)
    eng = AMFEA(hetero_space, cfg, seed=3)
    eng.tell([r.individual_id for r in eng.ask()], np.arange(30.0))
    eng.ask()
    return eng


def parent_genes(eng, ids):
    return {int(i): g for i, g in zip(eng.population.ids, eng.population.genes)}


def test_crossover_touches_only_masked_shared_layers_and_mutation_only_without_mask(hetero_space):
    eng = make_engine(hetero_space)
    pop, batch, space = eng.population, eng.batch, hetero_space
    # Reconstruct each child's base parent from the pairing: children 2i, 2i+1 descend from a pair.
    genes_by_row = pop.genes
    for i in range(batch.ids.size):
        child = batch.genes[i]
        crossed = batch.helping[i] >= 0
        # The base parent is the population member equal to the child outside the touched region.
        dist = np.count_nonzero(genes_by_row != child, axis=1)
        base = int(np.argmin(dist))
        changed = np.flatnonzero(genes_by_row[base] != child)
        if not crossed:
            assert dist[base] <= max(3, 5 * space.dim * eng.mutation_prob)  # a few mutated genes only
            assert not batch.mask[i].any()
            continue
        allowed = np.zeros(space.dim, dtype=bool)
        for layer in np.flatnonzero(batch.mask[i]):
            start, stop = space.shared_layer_range(layer)
            allowed[start:stop] = True
        if batch.helping[i] == pop.skill[base] == batch.skill[i]:
            # same-task pair: that task's own layers may be crossed too
            for slot in space.task_slots[batch.skill[i]][space.shared_layers :]:
                allowed[slot.start : slot.stop] = True
        assert allowed[changed].all(), f"child {i} changed genes outside its masked layers"


def test_inter_task_crossover_never_changes_task_specific_layers(hetero_space):
    eng = make_engine(hetero_space)
    pop, batch, space = eng.population, eng.batch, hetero_space
    specific = np.zeros(space.dim, dtype=bool)
    specific[space.shared_dim :] = True
    n_inter = 0
    for i in np.flatnonzero((batch.helping >= 0) & (batch.helping != batch.skill)):
        base_candidates = np.flatnonzero(np.all(pop.genes[:, specific] == batch.genes[i, specific], axis=1))
        assert base_candidates.size >= 1  # task-specific genes are an exact copy of a parent's
        n_inter += 1
    assert n_inter > 0


def test_mfea_baseline_crosses_whole_genotype_then_mutates(hetero_space):
    eng = make_engine(hetero_space, variant="mfea")
    pop, batch = eng.population, eng.batch
    crossed = batch.helping >= 0
    assert crossed.any()
    # A crossed MFEA child differs from every parent in the task-specific part too (SBX over all genes).
    rows = np.flatnonzero(crossed & (batch.helping != batch.skill))
    for i in rows:
        assert np.all(np.any(pop.genes[:, hetero_space.shared_dim :] != batch.genes[i, hetero_space.shared_dim :],
                             axis=1))


def test_sbx_spread_follows_deb_and_agrawal_from_the_same_uniforms():
    from amfea_ros.core.operators import sbx_spread

    for eta in (2.0, 15.0):
        c = sbx_spread(np.random.default_rng(4), (200_000,), eta)
        u = np.random.default_rng(4).random(200_000, dtype=np.float32).astype(np.float64)
        beta = np.where(u <= 0.5, (2 * u) ** (1 / (eta + 1)), (1 / (2 * (1 - u))) ** (1 / (eta + 1)))
        np.testing.assert_allclose(c, beta, rtol=1e-6)  # float32 arithmetic against the float64 formula
        assert abs(np.mean(c <= 1.0) - 0.5) < 0.01  # half the children fall between their parents
