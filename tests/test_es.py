"""The evolution-strategy search (``search`` ars): the engine's protocol, exact checkpoints, determinism, transfer
learned from the candidates' success, and the budget that follows the unsolved tasks."""

import numpy as np
import pytest
from helpers import drive, quadratic_fitness

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace, load_engine, make_engine
from amfea_ros.core.es import CENTRE, MIGRANT, MINUS, PLUS, ESEngine


def es_config(**kw):
    return AMFEAConfig(**{"search": "ars", "pop_per_task": 3, "generations": 30, "es_directions": 6,
                          "es_step": 0.05, "es_noise": 0.05, **kw})


def synthetic(seed=0, tasks=3):
    space = UnifiedSpace([(4, 6, 2)] * tasks)
    rng = np.random.default_rng(seed)
    return space, [rng.uniform(-0.4, 0.4, space.task_param_count(k)) for k in range(tasks)]


def snapshot(engine):
    return ({k: v.copy() for k, v in engine.population.arrays().items()}, engine.rmp.copy(),
            {k: v.copy() for k, v in engine.state.search.items()})


def assert_same(a, b):
    for x, y in zip(a, b):
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            for key in x:
                np.testing.assert_array_equal(x[key], y[key], err_msg=key)
        else:
            np.testing.assert_array_equal(x, y)


def test_make_engine_picks_the_search():
    space, _ = synthetic()
    assert type(make_engine(space, AMFEAConfig())) is AMFEA
    assert isinstance(make_engine(space, es_config()), ESEngine)


@pytest.mark.parametrize("shaping", ["ars", "centred_rank"])
def test_every_task_improves_from_its_mean(shaping):
    space, targets = synthetic()
    engine = make_engine(space, es_config(es_shaping=shaping, es_top=4 if shaping == "ars" else 0), seed=1)
    records = drive(engine, quadratic_fitness(targets))
    for k in range(3):
        assert records[-1]["best_fitness"][k] > 0.5 * records[0]["best_fitness"][k], (k, records[-1])
    assert all(records[-1]["es_directions"][k] == 6 for k in range(3))


def test_a_batch_has_centre_pairs_candidates_and_the_archive_again():
    space, targets = synthetic()
    engine = make_engine(space, es_config(es_migrants=2), seed=0, reevaluate=True)
    drive(engine, quadratic_fitness(targets), stop_after=0)
    assert engine.ask_known() == []  # the archive's rows follow the shares its generation draws
    engine.ask()
    role, batch = engine.state.search["role"], engine.batch
    for k in range(3):
        own = batch.skill == k
        assert [(role[own] == r).sum() for r in (CENTRE, PLUS, MINUS, MIGRANT)] == [1, 6, 6, 2]
        assert (batch.source_row[own] >= 0).sum() == 3  # its archive, evaluated again
    centre = batch.genes[(batch.skill == 0) & (role == CENTRE)][0]
    plus, minus = batch.genes[(batch.skill == 0) & (role == PLUS)], batch.genes[(batch.skill == 0) & (role == MINUS)]
    np.testing.assert_allclose((plus + minus) / 2, np.broadcast_to(centre, plus.shape), atol=1e-6)  # antithetic


def any_order_and_a_resume_give_the_same_run(config, engine_class, tmp_path):
    """Results in shuffled chunks, and a checkpoint mid-batch resumed, give the run of results in order."""
    space, targets = synthetic()
    fit = quadratic_fitness(targets)
    runs = []
    for shuffle, chunk in ((None, None), (3, 4)):
        np.random.seed(shuffle or 0)  # numpy's global generator plays no part
        engine = make_engine(space, config, seed=4, reevaluate=True)
        runs.append((drive(engine, fit, shuffle_seed=shuffle, chunk=chunk), snapshot(engine)))
    assert runs[0][0] == runs[1][0]
    assert_same(runs[0][1], runs[1][1])

    part = make_engine(space, config, seed=4, reevaluate=True)
    records = drive(part, fit, stop_after=3)
    requests = part.ask()[:7]  # part of generation 4 told before the checkpoint
    part.tell([r.individual_id for r in requests], [fit(part, r) for r in requests])
    part.save(tmp_path / "ckpt")
    resumed = load_engine(tmp_path / "ckpt")
    assert isinstance(resumed, engine_class)
    records += drive(resumed, fit)
    assert records == runs[0][0]
    assert_same(snapshot(resumed), runs[0][1])


def test_results_in_any_order_and_a_resumed_checkpoint_give_the_same_run(tmp_path):
    any_order_and_a_resume_give_the_same_run(es_config(generations=8), ESEngine, tmp_path)


def twins_learn_more_transfer_than_strangers(config):
    """Tasks 0 and 1 share an optimum, task 2 has another: the candidates from the twin succeed more often, so the
    RMP between the twins ends above the RMP with task 2 (three seeds); returns the last twin and stranger."""
    space = UnifiedSpace([(4, 6, 2)] * 3)
    twins, others = [], []
    for seed in range(3):
        rng = np.random.default_rng(50 + seed)
        twin, other = rng.uniform(-0.5, 0.5, (2, space.task_param_count(0)))
        engine = make_engine(space, config, seed=seed)
        drive(engine, quadratic_fitness([twin, twin, other]))
        r = engine.rmp.mean(axis=2)
        twins.append((r[0, 1] + r[1, 0]) / 2)
        others.append((r[0, 2] + r[2, 0] + r[1, 2] + r[2, 1]) / 4)
    assert np.mean(twins) > np.mean(others) + 0.1, (twins, others)
    return space, twin, other


def test_transfer_is_learned_between_twins_and_not_with_no_transfer():
    space, twin, other = twins_learn_more_transfer_than_strangers(
        es_config(generations=40, es_migrants=4, rmp_update="symmetric"))
    engine = make_engine(space, es_config(variant="no_transfer", generations=5), seed=0)
    records = drive(engine, quadratic_fitness([twin, twin, other]))
    assert all(np.sum(r["crossovers"]) == 0 for r in records)
    assert np.all(engine.rmp[~np.eye(3, dtype=bool)] == 0)


def test_solved_tasks_give_their_directions_to_the_unsolved():
    """Task 0 succeeds from the start; after the window it keeps 2 pairs, the 4 it frees go to tasks 1 and 2; the
    total per generation is unchanged."""
    space, targets = synthetic()
    cfg = es_config(generations=10, es_solved_success=0.8, es_solved_directions=2, es_solved_window=3)
    engine = make_engine(space, cfg, seed=0, reevaluate=True)
    fit = quadratic_fitness(targets)
    records = []
    while not engine.done:
        requests = engine.ask()
        records += engine.tell([r.individual_id for r in requests], [fit(engine, r) for r in requests],
                               success=[1.0 if r.task == 0 else 0.0 for r in requests])
    assert records[0]["es_directions"] == [6, 6, 6]
    assert records[-1]["es_directions"] == [2, 8, 8]
    assert records[-1]["es_solved"] == [True, False, False]
    assert {r["evaluations"] for r in records[1:]} == {records[-1]["evaluations"]}


def test_the_ga_checkpoint_holds_no_search_arrays(tmp_path):
    space, targets = synthetic()
    engine = AMFEA(space, AMFEAConfig(pop_per_task=4, generations=1), seed=0)
    drive(engine, quadratic_fitness(targets))
    engine.save(tmp_path / "ga")
    with np.load(tmp_path / "ga.npz") as data:
        assert not [name for name in data.files if name.startswith("search_")]


def test_an_archive_larger_than_a_first_generation_is_refused_when_configured():
    with pytest.raises(ValueError, match="pop_per_task 60 is more than the 19 evaluations"):
        es_config(pop_per_task=60, es_directions=8, es_migrants=2)


def test_the_first_generation_crosses_nothing_since_no_task_has_an_elite_yet():
    space, targets = synthetic()
    engine = make_engine(space, es_config(es_migrants=3, rmp_init=1.0), seed=0)
    records = drive(engine, quadratic_fitness(targets), stop_after=0)
    assert np.sum(records[0]["crossovers"]) == 0
    np.testing.assert_array_equal(engine.rmp, np.ones_like(engine.rmp))  # no tie counted against transfer
    engine.ask()
    assert (engine.batch.helping >= 0).any()  # from generation 1 the candidates cross (rmp 1)


def test_centred_ranks_of_equal_returns_do_not_move_the_mean():
    space, _ = synthetic()
    engine = make_engine(space, es_config(es_shaping="centred_rank"), seed=0)
    start = engine.means.copy()
    requests = engine.ask()
    engine.tell([r.individual_id for r in requests], [1.0] * len(requests))
    np.testing.assert_array_equal(engine.means, start)
