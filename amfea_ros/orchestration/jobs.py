"""What a run asks to be evaluated, for the runner and the evolver node alike: a generation's individuals (training
goals) and, on the run's cadence, the best policy of every task on held-out goals (Metaworld's own protocol).

After a generation completes, both follow one sequence: :func:`held_out_due` gives the held-out jobs due (none,
mostly); whoever evaluates them (the runner's pool at once, the evolver's evaluators over leases) hands the results
to :func:`add_held_out`, which puts them into the generation's record; then the record goes into the run
directory (:meth:`amfea_ros.orchestration.rundir.RunDirectory.record`)."""

from __future__ import annotations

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


def jobs_for(engine: AMFEA, settings: Settings) -> list[EvalJob]:
    """The engine's pending individuals as evaluation jobs (decoded parameters of their own task)."""
    requests = engine.ask()
    if not requests:
        return []
    seeds = training_seeds(settings, requests[0].generation)
    archs = engine.space.architectures
    return [EvalJob(r.individual_id, engine.task_names[r.task], archs[r.task], engine.decode(r.individual_id), seeds)
            for r in requests]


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
    """A held-out evaluation's results (by task index) and its duration, into the generation's record."""
    record.update(summarize(engine.task_names, results))
    record["held_out_time"] = seconds


def held_out_jobs(engine: AMFEA, settings: Settings, episodes: int) -> list[HeldOutJob]:
    """The best individual of every task (by fitness, Algorithm 1 line 32), to judge on held-out goals."""
    tasks = tuple(engine.task_names)
    jobs = []
    for k in range(engine.num_tasks):
        best = engine.best(k)
        jobs.append(HeldOutJob.of(k, tasks, k, settings.evaluation.held_out_seed, engine.space.architectures[k],
                                  best["params"], settings.space.activation, episodes,
                                  fast=settings.evaluator.fast_env))
    return jobs
