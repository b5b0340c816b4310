"""The synchronous driver: the engine and a worker pool of Metaworld evaluators, writing a run directory.

Command line: ``python -m amfea_ros.runner --tasks MT10 --generations 50 --output-dir runs/mt10`` (``--help`` for
every flag; each is a setting of :mod:`amfea_ros.settings`).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

from .envs import EvalSettings, EvaluatorPool
from .envs.engines import new_engine
from .learn.guide import check_learner
from .orchestration.jobs import AfterGeneration, jobs_for
from .orchestration.rundir import RunDirectory, RunDirError, claim
from .runlog import progress_line
from .settings import RUN_SECTIONS, Settings, add_arguments, parse
from .video import VIDEOS_HELP

RUNNER_EXTRA = ("fast_env", "workers")
"""Settings of the evaluator section that the runner uses (its pool)."""


def run(settings: Settings, *, progress=None, given: frozenset[str] | None = None) -> dict:
    """Run to ``generations`` (or resume and finish). Returns the summary also written to disk. The folder is
    claimed first (:func:`.orchestration.rundir.claim`: RunDirError, before anything is written, when it may not
    be used); a stop (Ctrl-C, SIGTERM, an error, a full disk) checkpoints where the run stands and writes a summary
    that says ``"complete": false`` and why, then re-raises."""
    check_learner(settings)
    settings, lock = claim(settings, given)
    rundir = RunDirectory(settings, lock)
    try:
        engine = rundir.open()
        resumed = engine is not None
        if engine is None:
            engine = new_engine(settings)
        if settings.learner.learner != "none":
            from .learn.guide import CriticGuide

            rundir.learner = CriticGuide(engine, settings, rundir.paths.learner)
            if resumed:
                rundir.learner.load(engine.generation)
        if progress is not None:
            progress({"output_dir": str(rundir.path), "starts": rundir.start})
        try:
            evolve(engine, rundir, settings, progress)
        except BaseException as exc:
            reason = "interrupted" if isinstance(exc, KeyboardInterrupt | Terminated) else f"error: {exc!r}"
            rundir.stop(engine, reason)
            raise
        return rundir.write_summary(engine)
    finally:
        rundir.release()


def evolve(engine, rundir: RunDirectory, settings: Settings, progress=None) -> None:
    """Generations until the engine is done, each recorded in the run directory."""
    start = time.perf_counter()
    pool = EvaluatorPool(EvalSettings.of(settings), settings.evaluator.workers, fast=settings.evaluator.fast_env)
    with pool:
        redo = rundir.final_record_to_redo(engine)
        if redo is not None:  # a stop cut the final evaluation short: it is done now
            try:
                evaluate_due(engine, settings, pool, redo)
            finally:  # stopped again: what was done of it is recorded
                rundir.record(engine, redo)
            if progress is not None:
                progress(redo)
        learner = rundir.learner
        while not engine.done:
            t0 = time.perf_counter()
            jobs = jobs_for(engine, settings, record=learner is not None)  # builds the offspring on first ask
            t1 = time.perf_counter()
            ids, fit, suc, steps, faults, seconds = [], [], [], [], 0, 0.0
            for key, result in pool.imap(jobs):
                seconds += result.seconds  # core-seconds in episodes, each by its worker's clock
                ids.append(key)
                fit.append(result.fitness)
                suc.append(result.success)
                steps.append(result.steps)
                faults += bool(result.error)
                if learner is not None:
                    learner.add(key, engine.skill_factor(key), result.transitions)
            t2 = time.perf_counter()
            records = engine.tell(ids, fit, suc, steps)  # selection and RMP update
            t3 = time.perf_counter()
            for record in records:
                record.update(train_time=(t1 - t0) + (t3 - t2), eval_time=t2 - t1, faults=faults, episode_time=seconds)
                if learner is not None:  # the agents learn from the generation and offer their actors
                    record.update(learner.after_generation(engine, record))
                try:
                    evaluate_due(engine, settings, pool, record)
                finally:  # a stop during the evaluations still records the generation (a resume redoes them)
                    record["wall_time"] = time.perf_counter() - start
                    rundir.record(engine, record)
                if progress is not None:
                    progress(record)


def evaluate_due(engine, settings: Settings, pool: EvaluatorPool, record: dict) -> None:
    """The evaluations due after the generation of ``record`` (:class:`.orchestration.jobs.AfterGeneration`), into
    it, on the pool."""
    after = AfterGeneration(engine, settings, record)
    while not after.done:
        t = time.perf_counter()
        results = dict(pool.imap(after.jobs))
        after.deliver(results, time.perf_counter() - t)


def parser(description: str = "Run A-MFEA-RL on Metaworld (no ROS).") -> argparse.ArgumentParser:
    p = add_arguments(argparse.ArgumentParser(description=description), RUN_SECTIONS, RUNNER_EXTRA)
    p.add_argument("--videos", action="store_true", help=VIDEOS_HELP)
    return p


def print_progress(record: dict) -> None:
    if "generation" not in record:
        print(f"run folder: {record['output_dir']}" + (f" (start {record['starts']})" if record["starts"] > 1
                                                      else ""), flush=True)
        return
    print(f"{progress_line(record)}  eval {record['eval_time']:.1f}s  train {record['train_time']:.2f}s", flush=True)


class Terminated(BaseException):
    """SIGTERM, raised where the runner stands (a BaseException, so that no fault handler takes it)."""


def _terminate(signum, frame) -> None:
    raise Terminated


def run_command(settings: Settings, given: frozenset[str] | None = None, videos: bool = False) -> int:
    """:func:`run` as the command line runs it: progress printed, SIGTERM and SIGINT stop the run (checkpointed),
    the summary printed at the end; returns the exit status (0 done, 2 folder refused, 130 / 143 interrupted, 1 a
    failed write), with the reason on stderr."""
    previous = signal.signal(signal.SIGTERM, _terminate)
    # Ctrl-C / SIGINT stops the run even where it was started ignoring SIGINT (a background job of a shell without
    # job control: Python then installs no KeyboardInterrupt handler)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        summary = run(settings, progress=print_progress, given=given)
    except RunDirError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, Terminated) as exc:
        print("interrupted: the run folder above holds its checkpoint, best policies and a summary saying "
              "complete: false; --resume --output-dir DIR continues it", file=sys.stderr, flush=True)
        return 143 if isinstance(exc, Terminated) else 130
    except OSError as exc:  # a write that failed mid-run (disk full, folder removed)
        print(f"error: {exc}; the run stopped; its last checkpoint is intact", file=sys.stderr, flush=True)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
    print(json.dumps(summary, indent=1))
    if videos:
        from .video import film_run

        print(film_run(summary["output_dir"]), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    settings, args = parse(parser(), argv)
    return run_command(settings, args.given, args.videos)


if __name__ == "__main__":
    raise SystemExit(main())
