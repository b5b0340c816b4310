"""The separable CMA-ES search (``search`` cma): pycma's ask/tell per task in the ES frame, with the engine's
protocol, exact checkpoints, determinism and transfer unchanged."""

import pickle

import numpy as np
import pytest
from helpers import drive, quadratic_fitness
from test_es import any_order_and_a_resume_give_the_same_run, synthetic, twins_learn_more_transfer_than_strangers

from amfea_ros.core import AMFEAConfig, make_engine
from amfea_ros.core.cma_es import CMAEngine, _dump, _load
from amfea_ros.core.es import CENTRE, MIGRANT, PLUS


def cma_config(**kw):
    return AMFEAConfig(**{"search": "cma", "pop_per_task": 3, "generations": 30, "es_directions": 6,
                          "es_noise": 0.1, **kw})


def test_make_engine_picks_cma_and_every_task_improves():
    space, targets = synthetic()
    engine = make_engine(space, cma_config(), seed=1)
    assert isinstance(engine, CMAEngine)
    records = drive(engine, quadratic_fitness(targets))
    for k in range(3):
        assert records[-1]["best_fitness"][k] > 0.5 * records[0]["best_fitness"][k], (k, records[-1])
    assert np.all(engine.step_sizes < 0.1 * engine._gene_per_param)  # the step adapted down near the optimum


def test_a_batch_holds_the_strategies_samples_around_the_centre():
    space, targets = synthetic()
    engine = make_engine(space, cma_config(es_migrants=2), seed=0)
    drive(engine, quadratic_fitness(targets), stop_after=0)
    engine.ask()
    role, batch = engine.state.search["role"], engine.batch
    for k in range(3):
        own = batch.skill == k
        assert [(role[own] == r).sum() for r in (CENTRE, PLUS, MIGRANT)] == [1, 12, 2]
        samples = batch.genes[own & (role == PLUS)]
        np.testing.assert_allclose(samples, engine.state.search["asked"][k].astype(np.float32))
        np.testing.assert_allclose(batch.genes[own & (role == CENTRE)][0], engine.means[k].astype(np.float32))


def test_results_in_any_order_and_a_resumed_checkpoint_give_the_same_run(tmp_path):
    any_order_and_a_resume_give_the_same_run(cma_config(generations=8), CMAEngine, tmp_path)


def test_transfer_is_learned_between_twins():
    twins_learn_more_transfer_than_strangers(cma_config(generations=40, es_migrants=4, rmp_update="symmetric"))


def test_a_budget_that_moves_between_tasks_is_refused_under_cma():
    with pytest.raises(ValueError, match="es_solved_success needs search ars"):
        cma_config(es_solved_success=0.8)


def test_a_checkpoint_that_names_other_code_is_refused():
    class Evil:
        def __reduce__(self):
            return (print, ("unpickled",))

    space, _ = synthetic()
    strategies = make_engine(space, cma_config(), seed=0)._strategies()
    np.testing.assert_array_equal(_dump(strategies), _dump(_load(_dump(strategies))))
    with pytest.raises(pickle.UnpicklingError, match="builtins.print"):
        _load(np.frombuffer(pickle.dumps(Evil()), dtype=np.uint8))
