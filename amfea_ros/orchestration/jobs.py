"""What a run asks to be evaluated, for the runner and the evolver node alike: a generation's individuals (training
goals) and, on the run's cadence, the best policy of every task on held-out goals (Metaworld's own protocol).

After a generation completes, both follow one sequence, :class:`AfterGeneration`: the validation that chooses the
deployed policies (after the last generation, :func:`validation_due` / :func:`add_validation`), then the held-out
evaluation (:func:`held_out_due` / :func:`add_held_out`; none, mostly). Whoever evaluates the jobs (the runner's
pool at once, the evolver's evaluators over leases) delivers their results, which go into the generation's record;
then the record goes into the run directory (:meth:`amfea_ros.orchestration.rundir.RunDirectory.record`)."""

from __future__ import annotations

import time

import numpy as np

from ..core import AMFEA
from ..envs.held_out import HeldOutJob, HeldOutResult, summarize
from ..envs.metaworld_env import episode_seeds
from ..envs.pool import EvalJob
from ..settings import RANDOMIZED_GOALS, Settings


def training_seeds(settings: Settings, generation: int) -> tuple[int, ...] | None:
    """The goal seeds of a generation's E episodes with randomized goals (common to every individual of it; with
    ``per_episode`` goals each evaluation derives its own from them and the individual's id)."""
    ev = settings.evaluation
    if ev.goals not in RANDOMIZED_GOALS:
        return None
    return tuple(episode_seeds(settings.run.seed, generation, ev.episodes))


def jobs_for(engine: AMFEA, settings: Settings, record: bool = False) -> list[EvalJob]:
    """The engine's pending individuals as evaluation jobs (decoded parameters of their own task); ``record``:
    each asks for its episodes' transitions (a learner's)."""
    requests = engine.ask()
    if not requests:
        return []
    seeds = training_seeds(settings, requests[0].generation)
    archs = engine.space.architectures
    return [EvalJob(r.individual_id, engine.task_names[r.task], archs[r.task], engine.decode(r.individual_id), seeds,
                    record=record) for r in requests]


def held_out_episodes(settings: Settings, generation: int, done: bool) -> int:
    """Episodes per task of the held-out evaluation due after ``generation`` (0: none is due)."""
    ev = settings.evaluation
    if done:
        return ev.held_out_episodes
    if ev.held_out_every and generation % ev.held_out_every == 0 and ev.held_out_episodes:
        return min(ev.held_out_subset_episodes, ev.held_out_episodes)
    return 0


def held_out_due(engine: AMFEA, settings: Settings, record: dict) -> list[HeldOutJob]:
    """The held-out jobs due after the generation of ``record`` (empty when none is due)."""
    episodes = held_out_episodes(settings, record["generation"], engine.done)
    return held_out_jobs(engine, settings, episodes) if episodes else []


def add_held_out(record: dict, engine: AMFEA, results: dict[int, HeldOutResult], seconds: float) -> None:
    """A held-out evaluation's results (by job key) and its duration, into the generation's record. After a
    deployment by validation it also holds what the best by fitness would have scored
    (``held_out_success_by_fitness``: the lever's gain on the same population)."""
    k_tasks = engine.num_tasks
    record.update(summarize(engine.task_names, {k: results[k] for k in range(k_tasks)}))
    if engine.state.deployed:
        by_fitness = [results.get(k_tasks + k, results[k]).success for k in range(k_tasks)]
        record.update(held_out_success_by_fitness=float(np.mean(by_fitness)),
                      held_out_success_by_fitness_per_task=by_fitness)
        record["held_out_env_steps"] += sum(results[key].steps for key in results if key >= k_tasks)
    record.update(held_out_time=seconds, held_out_episode_time=episode_seconds(results))


def held_out_jobs(engine: AMFEA, settings: Settings, episodes: int) -> list[HeldOutJob]:
    """The deployed policy of every task (the best individual by fitness, Algorithm 1 line 32, unless validation
    chose another), to judge on held-out goals; where validation deployed another, the best by fitness too (key
    K + task)."""
    tasks, pop = tuple(engine.task_names), engine.population
    jobs = []
    for k in range(engine.num_tasks):
        best = engine.best(k)
        chosen = [(k, best["params"])]
        if best["rank"] > 1:
            chosen.append((engine.num_tasks + k, engine.decode(int(pop.ids[engine.ranked(k)[0]]))))
        jobs += [HeldOutJob.of(key, tasks, k, settings.evaluation.held_out_seed, engine.space.architectures[k],
                               params, settings.space.activation, episodes, fast=settings.evaluator.fast_env)
                 for key, params in chosen]
    return jobs


def validation_due(engine: AMFEA, settings: Settings) -> list[HeldOutJob]:
    """The validation due after the generation just completed (none but after the last one, when the run deploys
    by validation and has not chosen yet): the ``validation_candidates`` best members of every task by fitness,
    each judged by Metaworld's protocol for ``validation_episodes`` on the goal sets of ``validation_seed``, which
    are not the held-out ones (job key: task x candidates + rank - 1)."""
    ev = settings.evaluation
    if not (engine.done and ev.validation_candidates) or engine.state.deployed:
        return []
    tasks, pop, n = tuple(engine.task_names), engine.population, ev.validation_candidates
    return [HeldOutJob.of(k * n + j, tasks, k, ev.validation_seed, engine.space.architectures[k],
                          engine.decode(int(pop.ids[row])), settings.space.activation, ev.validation_episodes,
                          fast=settings.evaluator.fast_env)
            for k in range(engine.num_tasks) for j, row in enumerate(engine.ranked(k)[:n])]


def add_validation(record: dict, engine: AMFEA, settings: Settings, results: dict[int, HeldOutResult],
                   seconds: float) -> None:
    """Every task deploys the candidate with the highest validation success (ties: the better by fitness), the
    validation's env steps count toward the run's, and the choice goes into the generation's record (before its
    held-out evaluation, which then judges the deployed policies)."""
    candidates = settings.evaluation.validation_candidates
    chosen, ranks, success, steps = {}, [], [], 0
    for k in range(engine.num_tasks):
        rows = engine.ranked(k)[:candidates]
        scores = [results[k * candidates + j].success for j in range(rows.size)]
        j = int(np.argmax(scores))  # the first maximum: the best-ranked of the tied
        chosen[k] = int(engine.population.ids[rows[j]])
        ranks.append(j + 1)
        success.append(float(scores[j]))
        steps += sum(results[k * candidates + i].steps for i in range(rows.size))
    # the record first, the engine last: a stop in between leaves an engine that has not chosen, and a resume
    # validates again (the same choice), never a choice the record does not hold
    record.update(validation_rank=ranks, validation_success=success, validation_env_steps=steps,
                  validation_time=seconds, validation_episode_time=episode_seconds(results),
                  env_steps_total=engine.env_steps_total + steps)
    engine.deploy(chosen, steps)


def episode_seconds(results: dict[int, HeldOutResult]) -> float:
    """The seconds of a phase's episodes, summed over the workers that ran them, each by its own clock."""
    return float(sum(r.seconds for r in results.values()))


class AfterGeneration:
    """The evaluations due after a generation, in their order, for the runner and the evolver alike: the validation
    that chooses the deployed policies (after the last generation), then a held-out evaluation. ``jobs`` is what to
    evaluate now (None: ``record`` holds everything and may be logged); :meth:`deliver` folds the results of those
    jobs into the record and moves on to the next phase.

    Each phase counts its episodes' seconds from its results (the training episodes' are the driver's to record:
    ``episode_time``, the runner's; none in an evolver, whose evaluators run them)."""

    def __init__(self, engine: AMFEA, settings: Settings, record: dict) -> None:
        self.record = record
        self._phases = self._sequence(engine, settings, record)
        self.jobs: list[HeldOutJob] | None = next(self._phases, None)
        self.since = time.perf_counter()  # when ``jobs`` became due

    @staticmethod
    def _sequence(engine: AMFEA, settings: Settings, record: dict):
        validation = validation_due(engine, settings)
        if validation:  # the choice of the deployed policies comes before their held-out evaluation
            results, seconds = yield validation
            add_validation(record, engine, settings, results, seconds)
        held_out = held_out_due(engine, settings, record)
        if held_out:
            results, seconds = yield held_out
            add_held_out(record, engine, results, seconds)

    @property
    def done(self) -> bool:
        return self.jobs is None

    def deliver(self, results: dict[int, HeldOutResult], seconds: float) -> None:
        """The results of ``jobs`` (by job key), evaluated in ``seconds``."""
        if self.jobs is None:
            raise RuntimeError("no evaluation is due: the record is complete")
        try:
            self.jobs = self._phases.send((results, seconds))
        except StopIteration:
            self.jobs = None
        self.since = time.perf_counter()


class RecordQueue:
    """A completed generation's record on its way into the evolver's run log: first the evaluations due after its
    generation (:class:`AfterGeneration`, leased through the scheduler's held-out queue before any further training
    work; the next generation waits for them), then the record, held for :meth:`take` once the next generation's
    leases are out, so that the hosts work while it is written.

    Args:
        engine, settings: the run's.
        scheduler: where held-out jobs are queued and their results come back (``queue_held_out``,
            ``held_out_done``, ``held_out_results``).
        clock: the evolver's :class:`~amfea_ros.orchestration.timing.GenerationClock` (a record's ``logged()``
            timings are taken when it is complete).
    """

    def __init__(self, engine: AMFEA, settings: Settings, scheduler, clock) -> None:
        self.engine, self.settings, self.scheduler, self.clock = engine, settings, scheduler, clock
        self.after: AfterGeneration | None = None
        self.ready: dict | None = None

    @property
    def evaluating(self) -> bool:
        """Evaluations due after a generation are out (the next generation waits for them)."""
        return self.after is not None

    def add(self, record: dict) -> None:
        """A generation's record, complete but for the evaluations due after it."""
        self.after = AfterGeneration(self.engine, self.settings, record)
        self._due()

    def poll(self) -> None:
        """The results of the due evaluations, once every one is back."""
        if self.after is not None and self.scheduler.held_out_done:
            self.after.deliver(self.scheduler.held_out_results, time.perf_counter() - self.after.since)
            self._due()

    def _due(self) -> None:
        if not self.after.done:
            self.scheduler.queue_held_out(self.after.jobs)
            return
        record, self.after = self.after.record, None
        record.update(self.clock.logged())
        self.ready = record

    def take(self) -> dict | None:
        """The record to write now, if one is complete (each once)."""
        record, self.ready = self.ready, None
        return record

    def cut_short(self) -> dict | None:
        """On a stop: the record whose evaluations were still out, to go into the log without them (each once)."""
        record = None if self.after is None else self.after.record
        self.after = None
        return record
