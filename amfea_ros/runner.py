"""The synchronous driver: the engine and a worker pool of Metaworld evaluators, writing a run directory.

Command line: ``python -m amfea_ros.runner --tasks MT10 --generations 50 --output-dir runs/mt10`` (``--help`` for
every flag; each is a setting of :mod:`amfea_ros.settings`).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from .core import AMFEA
from .envs import EvalJob, EvalSettings, EvaluatorPool
from .envs.metaworld_env import episode_seeds
from .rundir import RunDirectory
from .settings import RUN_SECTIONS, Settings, add_arguments, parse

RUNNER_EXTRA = ("fast_env", "workers")
"""Settings of the evaluator section that the runner uses (its pool)."""


def jobs_for(engine: AMFEA, settings: Settings) -> list[EvalJob]:
    """The engine's pending individuals as evaluation jobs (decoded parameters of their own task)."""
    requests = engine.ask()
    if not requests:
        return []
    ev = settings.evaluation
    seeds = (tuple(episode_seeds(settings.run.seed, requests[0].generation, ev.episodes))
             if ev.goals == "random" else None)
    archs = engine.space.architectures
    return [EvalJob(r.individual_id, engine.task_names[r.task], archs[r.task], engine.decode(r.individual_id), seeds)
            for r in requests]


def run(settings: Settings, *, progress=None) -> dict:
    """Run to ``generations`` (or resume and finish). Returns the summary also written to disk."""
    rundir = RunDirectory(settings)
    engine = rundir.open()
    start = time.perf_counter()
    pool = EvaluatorPool(EvalSettings.of(settings), settings.evaluator.workers, fast=settings.evaluator.fast_env)
    with pool:
        while not engine.done:
            t0 = time.perf_counter()
            jobs = jobs_for(engine, settings)  # builds the offspring (operators) on first ask of a generation
            t1 = time.perf_counter()
            ids, fit, suc, steps, faults = [], [], [], [], 0
            for key, result in pool.imap(jobs):
                ids.append(key)
                fit.append(result.fitness)
                suc.append(result.success)
                steps.append(result.steps)
                faults += bool(result.error)
            t2 = time.perf_counter()
            records = engine.tell(ids, fit, suc, steps)  # selection and RMP update
            t3 = time.perf_counter()
            for record in records:
                record.update(train_time=(t1 - t0) + (t3 - t2), eval_time=t2 - t1, faults=faults,
                              wall_time=time.perf_counter() - start)
                rundir.record(engine, record)
                if progress is not None:
                    progress(record)
    return rundir.write_summary(engine)


def parser(description: str = "Run A-MFEA-RL on Metaworld (no ROS).") -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(description=description), RUN_SECTIONS, RUNNER_EXTRA)


def print_progress(record: dict) -> None:
    succ = " ".join(f"{s:.0f}" for s in record["best_success"])
    print(f"gen {record['generation']:4d}  mean best success {np.mean(record['best_success']):.2f}  [{succ}]  "
          f"eval {record['eval_time']:.1f}s  train {record['train_time']:.2f}s", flush=True)


def main(argv: list[str] | None = None) -> int:
    settings, _ = parse(parser(), argv)
    summary = run(settings, progress=print_progress)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
