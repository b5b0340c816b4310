"""The run directory: everything a run writes, in one place, for the runner, the evolver node and the experiments.

    <output_dir>/config.json        the settings tree of the run
    <output_dir>/run_log.jsonl      one record per generation (amfea_ros.runlog)
    <output_dir>/checkpoint.npz     the engine state (+ checkpoint.json); every checkpoint_every generations, at the
                                    end and on a stop
    <output_dir>/best/<k>_<task>.npz  the best policy of every task
    <output_dir>/summary.json       the outcome of a finished run
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .core import AMFEA, UnifiedSpace, architecture
from .runlog import RunLog
from .settings import Settings

CHECKPOINT_NAME = "checkpoint"


def new_engine(settings: Settings) -> AMFEA:
    """The engine of a fresh run of ``settings``. With randomized goals the survivors are evaluated again with every
    generation's offspring, on the same goals (common random numbers; docs/algorithm.md)."""
    tasks = settings.run.task_list
    space = UnifiedSpace([architecture(t) for t in tasks], shared_layers=settings.space.shared_layers)
    return AMFEA(space, settings.algorithm, seed=settings.run.seed, task_names=tasks,
                 reevaluate=settings.evaluation.goals == "random")


class RunDirectory:
    """The files of one run. :meth:`open` starts or resumes it; :meth:`record` logs a generation and checkpoints on
    the run's cadence; :meth:`write_summary` ends it."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.path = Path(settings.run.output_dir)
        self.log = RunLog(self.path / "run_log.jsonl")

    @property
    def checkpoint_path(self) -> Path:
        return self.path / CHECKPOINT_NAME

    def open(self) -> AMFEA:
        """Record the settings, and return a fresh engine or, with ``resume``, the checkpointed one (the run log is
        cut back to the checkpoint's generation)."""
        self.path.mkdir(parents=True, exist_ok=True)
        (self.path / "config.json").write_text(json.dumps(self.settings.to_dict(), indent=1))
        ckpt = self.checkpoint_path
        if not (self.settings.run.resume and ckpt.with_suffix(".json").exists()):
            self.log.truncate(-1)
            return new_engine(self.settings)
        engine = AMFEA.load(ckpt)
        tasks, wanted = self.settings.run.task_list, self.settings.algorithm
        if engine.task_names != tasks:
            raise ValueError(f"checkpoint tasks {engine.task_names} differ from the requested {tasks}")
        saved = engine.config.to_dict()
        differ = sorted(k for k, v in wanted.to_dict().items() if k != "generations" and saved[k] != v)
        if differ:
            raise ValueError(f"checkpoint settings differ from the requested ones in {differ}; only generations may")
        engine.config = wanted  # a resumed run may be extended to more generations
        self.log.truncate(engine.generation if engine.population is not None else -1)
        return engine

    def record(self, engine: AMFEA, record: dict) -> None:
        """Append a generation's record; checkpoint every ``checkpoint_every`` generations and at the end."""
        self.log.append(record)
        if record["generation"] % self.settings.run.checkpoint_every == 0 or engine.done:
            self.checkpoint(engine)

    def checkpoint(self, engine: AMFEA) -> Path:
        return engine.save(self.checkpoint_path)

    def write_best_policies(self, engine: AMFEA) -> Path:
        """``best/<k>_<task>.npz`` per task: architecture, activation, flat params, fitness, success, generation."""
        out = self.path / "best"
        out.mkdir(parents=True, exist_ok=True)
        for k, task in enumerate(engine.task_names):
            b = engine.best(k)
            np.savez(out / f"{k:02d}_{task}.npz", task=task, architecture=np.array(engine.space.architectures[k]),
                     activation=self.settings.space.activation, params=b["params"], fitness=b["fitness"],
                     success=b["success"], generation=engine.generation)
        return out

    def write_summary(self, engine: AMFEA, **extra) -> dict:
        """Write the best policies and ``summary.json`` of a finished run; returns the summary."""
        best_dir = self.write_best_policies(engine)
        bests = [engine.best(k) for k in range(engine.num_tasks)]
        records = self.log.records()
        last = records[-1] if records else {}
        summary = {
            "generations": engine.generation,
            "tasks": engine.task_names,
            "held_out_success": last.get("held_out_success"),
            "held_out_success_per_task": last.get("held_out_success_per_task"),
            "held_out_episodes": last.get("held_out_episodes", 0),
            "training_success": float(np.mean([b["success"] for b in bests])),
            "best_fitness": [b["fitness"] for b in bests],
            "best_success": [b["success"] for b in bests],
            "mean_best_success": float(np.mean([b["success"] for b in bests])),
            "env_steps_total": engine.env_steps_total,
            "held_out_env_steps_total": sum(r.get("held_out_env_steps", 0) for r in records),
            "output_dir": str(self.path),
            "run_log": str(self.log.path),
            "best_policies": str(best_dir),
            **extra,
        }
        (self.path / "summary.json").write_text(json.dumps(summary, indent=1))
        return summary
