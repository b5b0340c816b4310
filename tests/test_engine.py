import numpy as np
import pytest
from helpers import drive, quadratic_fitness

from amfea_ros.core import AMFEA, VARIANTS, AMFEAConfig, TellError, UnifiedSpace, load_engine


def synthetic(seed=0):
    space = UnifiedSpace([(4, 6, 6, 2), (4, 6, 6, 2), (4, 6, 2)], shared_layers=2)
    rng = np.random.default_rng(seed)
    targets = [rng.uniform(-0.4, 0.4, space.task_param_count(k)) for k in range(3)]
    return space, targets


def state_arrays(engine):
    return {k: v.copy() for k, v in engine.population.arrays().items()}, engine.rmp.copy()


def assert_same_state(a, b):
    (pa, ra), (pb, rb) = a, b
    for key in pa:
        np.testing.assert_array_equal(pa[key], pb[key], err_msg=key)
    np.testing.assert_array_equal(ra, rb)


def test_results_in_any_order_give_identical_runs():
    space, targets = synthetic()
    cfg = AMFEAConfig(pop_per_task=8, generations=12)
    runs = []
    for shuffle, chunk in ((None, None), (1, 3), (2, 1)):
        eng = AMFEA(space, cfg, seed=5)
        recs = drive(eng, quadratic_fitness(targets), shuffle_seed=shuffle, chunk=chunk)
        runs.append((state_arrays(eng), recs))
    for other in runs[1:]:
        assert_same_state(runs[0][0], other[0])
        assert runs[0][1] == other[1]


def test_different_seeds_differ():
    space, targets = synthetic()
    cfg = AMFEAConfig(pop_per_task=8, generations=3)
    a, b = AMFEA(space, cfg, seed=1), AMFEA(space, cfg, seed=2)
    drive(a, quadratic_fitness(targets))
    drive(b, quadratic_fitness(targets))
    assert not np.array_equal(a.population.genes, b.population.genes)


@pytest.mark.parametrize("mid_batch", [False, True])
def test_checkpoint_resume_equals_uninterrupted(tmp_path, mid_batch):
    space, targets = synthetic()
    cfg = AMFEAConfig(pop_per_task=8, generations=10)
    fit = quadratic_fitness(targets)
    full = AMFEA(space, cfg, seed=7)
    full_records = drive(full, fit)

    part = AMFEA(space, cfg, seed=7)
    records = drive(part, fit, stop_after=4)
    if mid_batch:  # some of generation 5 told before the checkpoint
        requests = part.ask()[:5]
        part.tell([r.individual_id for r in requests], [fit(part, r) for r in requests])
    part.save(tmp_path / "ckpt")
    del part
    resumed = load_engine(tmp_path / "ckpt")
    records += drive(resumed, fit)
    assert records == full_records
    assert_same_state(state_arrays(full), state_arrays(resumed))


def test_tell_rejects_bad_results_and_accepts_each_once():
    space, targets = synthetic()
    eng = AMFEA(space, AMFEAConfig(pop_per_task=4, generations=2), seed=0)
    ids = [r.individual_id for r in eng.ask()]
    with pytest.raises(TellError, match="non-finite"):
        eng.tell(ids[:2], [1.0, float("nan")])
    with pytest.raises(TellError, match="not pending"):
        eng.tell([10_000], [1.0])
    with pytest.raises(TellError, match="success outside"):
        eng.tell(ids[:2], [1.0, 2.0], success=[0.5, float("nan")])
    with pytest.raises(TellError, match="success outside"):
        eng.tell(ids[:1], [1.0], success=[1.5])
    with pytest.raises(TellError, match="negative step"):
        eng.tell(ids[:1], [1.0], steps=[-3])
    assert len(eng.ask()) == len(ids)  # none of the rejected calls took anything
    eng.tell(ids[:1], [1.0])
    with pytest.raises(TellError, match="not pending"):
        eng.tell(ids[:2], [1.0, 2.0])  # ids[0] already told: nothing of this call is taken
    assert eng.pending(ids[1]) and not eng.pending(ids[0])
    assert len(eng.ask()) == len(ids) - 1


@pytest.mark.parametrize("rmp_update", ["reference", "symmetric"])
def test_learned_rmp_favours_twin_tasks_over_unrelated(rmp_update):
    """Tasks 0 and 1 share an optimum; task 2 has another. Across seeds the twin entries end up highest: in both
    directions above each other pair (its two directions averaged; the reference tensor is directional), and on
    average well above the other entries."""
    space = UnifiedSpace([(4, 8, 8, 2)] * 3)
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        twin, other = rng.uniform(-0.5, 0.5, (2, space.task_param_count(0)))
        eng = AMFEA(space, AMFEAConfig(pop_per_task=20, generations=60, rmp_update=rmp_update), seed=seed)
        drive(eng, quadratic_fitness([twin, twin, other]))
        r = eng.rmp.mean(axis=2)
        twins, others = [r[0, 1], r[1, 0]], [r[0, 2], r[2, 0], r[1, 2], r[2, 1]]
        assert min(twins) > max((r[0, 2] + r[2, 0]) / 2, (r[1, 2] + r[2, 1]) / 2), (seed, eng.rmp)
        assert np.mean(twins) > np.mean(others) + 0.1, (seed, eng.rmp)


@pytest.mark.parametrize("variant", VARIANTS)
def test_baselines_on_the_same_space(variant):
    space, targets = synthetic()
    eng = AMFEA(space, AMFEAConfig(pop_per_task=8, generations=16, variant=variant), seed=0)
    records = drive(eng, quadratic_fitness(targets))
    rmp = np.array(records[-1]["rmp"])
    crossed = np.array(records[-1]["crossovers"])
    inter = ~np.eye(3, dtype=bool)
    if variant == "no_transfer":
        assert np.all(rmp[inter] == 0) and crossed[inter].sum() == 0
    elif variant == "full_transfer":
        assert np.all(rmp[0, 1] == 1) and crossed[inter].sum() > 0
    elif variant == "mfea":
        assert np.all(rmp[0, 1] == 0.3)
    else:
        assert not np.all(rmp[0, 1] == 0.8)  # adapted
    assert all(last > first for first, last in zip(records[0]["best_fitness"], records[-1]["best_fitness"]))


def test_reevaluation_compares_survivors_and_offspring_on_the_same_goals(tmp_path):
    """A fitness whose level shifts each generation (like new goals): with re-evaluation every survivor carries the
    value measured in the current generation, and eq. (5) compares a child with its parent measured alongside it."""
    space, targets = synthetic()
    base = quadratic_fitness(targets)
    told = {}

    def noisy(engine, request):  # a generation-wide offset: every individual of a generation shares it
        value = base(engine, request) + 1000.0 * request.generation
        told[(request.generation, request.individual_id)] = value
        return value

    for reevaluate in (True, False):
        eng = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=6), seed=2, reevaluate=reevaluate)
        improvements, crossovers = 0, 0
        while not eng.done:
            requests = eng.ask()
            gen = requests[0].generation
            if gen > 0:
                assert len(requests) == (36 if reevaluate else 18)  # offspring, then P again
            genes = {r.individual_id: eng.genotype(r.individual_id).copy() for r in requests}
            (record,) = eng.tell([r.individual_id for r in requests], [noisy(eng, r) for r in requests])
            improvements += np.sum(record["improvements"])
            crossovers += np.sum(record["crossovers"])
            pop = eng.population
            if reevaluate:  # every survivor's fitness is this generation's measurement
                for i, f in zip(pop.ids, pop.fitness):
                    same = [rid for rid in genes if np.array_equal(genes[rid], pop.genes[pop.ids == i][0])]
                    assert any(told[(gen, rid)] == f for rid in same)
        if reevaluate:
            assert 0 < improvements < crossovers  # like with like: some children better, some worse
        else:
            assert improvements == crossovers > 0  # stale parents: every child looks better
        assert load_engine(eng.save(tmp_path / f"ckpt_{reevaluate}")).reevaluate is reevaluate


def test_a_deployed_member_replaces_the_best_until_the_next_generation(tmp_path):
    from dataclasses import replace

    space, targets = synthetic()
    cfg = AMFEAConfig(pop_per_task=6, generations=3)
    engine = AMFEA(space, cfg, seed=3)
    fit = quadratic_fitness(targets)
    drive(engine, fit, stop_after=2)
    with pytest.raises(RuntimeError, match="last generation"):  # a choice while selection still runs
        engine.deploy({0: int(engine.population.ids[engine.ranked(0)[2]])}, 0)
    drive(engine, fit)
    rows = engine.ranked(1)
    assert engine.best(1)["rank"] == 1 and engine.best(1)["individual_id"] == engine.population.ids[rows[0]]
    third, steps = int(engine.population.ids[rows[2]]), engine.env_steps_total
    with pytest.raises(ValueError, match="not a member of task 0"):
        engine.deploy({1: third, 0: third}, 5)
    assert engine.state.deployed == {} and engine.env_steps_total == steps  # refused whole
    engine.deploy({1: third}, 123)
    best = engine.best(1)
    assert (best["individual_id"], best["rank"], best["fitness"]) == (third, 3, engine.population.fitness[rows[2]])
    np.testing.assert_array_equal(best["params"], engine.space.decode_flat(engine.population.genes[rows[2]], 1))
    assert engine.best(0)["rank"] == 1  # the other tasks keep their best
    assert engine.env_steps_total == steps + 123

    engine.save(tmp_path / "ckpt")
    resumed = load_engine(tmp_path / "ckpt")
    assert resumed.best(1)["individual_id"] == third and resumed.env_steps_total == steps + 123
    resumed.config = replace(cfg, generations=4)  # extended: selection runs again and the choice is forgotten
    drive(resumed, fit)
    assert resumed.best(1)["rank"] == 1


def test_validation_deploys_the_most_successful_candidate_the_better_ranked_of_tied_ones():
    from amfea_ros.envs.held_out import HeldOutResult
    from amfea_ros.orchestration.jobs import add_validation
    from amfea_ros.settings import Settings

    space, targets = synthetic()
    engine = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=1), seed=3)
    drive(engine, quadratic_fitness(targets))
    settings = Settings().updated(validation_candidates=3)
    success = {0: (0.2, 0.6, 0.6), 1: (0.0, 0.0, 0.0), 2: (0.1, 0.0, 0.9)}  # by task, candidates best first
    results = {k * 3 + j: HeldOutResult(s, 0.0, 5, 100 * k + j, 0.0) for k, row in success.items()
               for j, s in enumerate(row)}
    steps, record = engine.env_steps_total, {}
    add_validation(record, engine, settings, results, 1.5)
    assert record["validation_rank"] == [2, 1, 3] and record["validation_success"] == [0.6, 0.0, 0.9]
    for k, rank in enumerate(record["validation_rank"]):
        assert engine.best(k)["individual_id"] == engine.population.ids[engine.ranked(k)[rank - 1]]
    assert record["validation_env_steps"] == sum(r.steps for r in results.values()) == 909
    assert record["env_steps_total"] == engine.env_steps_total == steps + 909

    # the held-out evaluation judges the deployed policies, and the best by fitness where another was deployed
    from amfea_ros.orchestration.jobs import add_held_out, held_out_jobs

    jobs = {job.key: job for job in held_out_jobs(engine, settings, 4)}
    assert sorted(jobs) == [0, 1, 2, 3, 5]  # K + task for tasks 0 and 2
    for key, row in ((0, engine.ranked(0)[1]), (3, engine.ranked(0)[0]), (1, engine.ranked(1)[0]),
                     (5, engine.ranked(2)[0])):
        np.testing.assert_array_equal(jobs[key].params, engine.space.decode_flat(engine.population.genes[row],
                                                                                 jobs[key].key % 3))
    held_out = {key: HeldOutResult(s, 0.0, 4, 10, 0.0) for key, s in ((0, 0.5), (1, 0.25), (2, 1.0), (3, 0.0),
                                                                     (5, 0.75))}
    add_held_out(record, engine, held_out, 2.0)
    assert record["held_out_success_per_task"] == [0.5, 0.25, 1.0]
    assert record["held_out_success_by_fitness_per_task"] == [0.0, 0.25, 0.75]
    assert record["held_out_success_by_fitness"] == pytest.approx(1 / 3) and record["held_out_env_steps"] == 50


def test_the_survivors_known_before_breeding_are_the_rows_ask_gives_them_and_told_first_change_nothing(tmp_path):
    """With re-evaluation, ``ask_known`` gives P's members under the ids and tasks the bred batch gives them, their
    networks decoded before the breeding equal after it, and a run that tells them before anything is bred (which
    breeds then) is the run told in ``ask``'s order, bit for bit, resumed from a checkpoint taken while they are
    known included. Without re-evaluation, before
    P exists and once the batch is made it gives nothing."""
    space, targets = synthetic()
    fit, cfg = quadratic_fitness(targets), AMFEAConfig(pop_per_task=6, generations=5)
    direct = AMFEA(space, cfg, seed=3, reevaluate=True)
    direct_records = drive(direct, fit)
    eng = AMFEA(space, cfg, seed=3, reevaluate=True)
    assert eng.ask_known() == []  # the initial population is bred, not known
    records = drive(eng, fit, stop_after=0)
    while not eng.done:
        known = eng.ask_known()
        assert len(known) == 18 and all(eng.pending(r.individual_id) for r in known)
        if eng.generation == 2:  # a checkpoint while they are known and nothing is bred: the resumed run asks alike
            eng = load_engine(eng.save(tmp_path / "mid"))
            assert eng.batch is None and eng.ask_known() == known
        params = {r.individual_id: eng.decode(r.individual_id).copy() for r in known}
        assert eng.batch is None  # nothing bred to answer those
        records += eng.tell([r.individual_id for r in known], [fit(eng, r) for r in known])
        asked = eng.ask()
        assert eng.ask_known() == [] and [r for r in asked if r.individual_id in params] == []  # told
        assert eng.batch.ids[-18:].tolist() == [r.individual_id for r in known] and eng.batch.told[-18:].all()
        for r in known:
            np.testing.assert_array_equal(eng.decode(r.individual_id), params[r.individual_id])
            assert eng.skill_factor(r.individual_id) == r.task and r.generation == eng.next_generation
        records += eng.tell([r.individual_id for r in asked], [fit(eng, r) for r in asked])
    assert records == direct_records
    assert_same_state(state_arrays(eng), state_arrays(direct))
    a, b = load_engine(eng.save(tmp_path / "a")), load_engine(direct.save(tmp_path / "b"))
    assert_same_state(state_arrays(a), state_arrays(b))
    fixed = AMFEA(space, cfg, seed=3)
    drive(fixed, fit, stop_after=0)
    assert fixed.ask_known() == []


def test_a_generations_children_are_views_of_its_batch_and_the_survivors_carry_their_own_genotypes():
    """Completing a generation copies no child's genotype but into the rows of the population it takes."""
    space, targets = synthetic()
    fit = quadratic_fitness(targets)
    eng = AMFEA(space, AMFEAConfig(pop_per_task=6, generations=3), seed=2, reevaluate=True)
    drive(eng, fit, stop_after=0)
    before = {int(i): row.copy() for i, row in zip(eng.population.ids, eng.population.genes)}
    requests = eng.ask()
    batch = eng.state.batch
    children = batch.children()
    assert np.shares_memory(children.genes, batch.genes)
    assert children.ids.tolist() == batch.ids[batch.source_row < 0].tolist()
    born = {int(i): row.copy() for i, row in zip(children.ids, children.genes)}
    eng.tell([r.individual_id for r in requests], [fit(eng, r) for r in requests])
    pop = eng.population
    assert not np.shares_memory(pop.genes, batch.genes)
    kept = [int(i) for i in pop.ids]
    assert any(i in born for i in kept) and any(i in before for i in kept)  # both children and parents survived
    for i, row in zip(kept, pop.genes):
        np.testing.assert_array_equal(row, born[i] if i in born else before[i])
