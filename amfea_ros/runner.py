"""The synchronous driver: the engine, a worker pool of Metaworld evaluators, run log, checkpoints, best policies.

Command line: ``python -m amfea_ros.runner --tasks MT10 --generations 50 --out runs/mt10`` (``--help`` for all).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from .core import AMFEA, AMFEAConfig, UnifiedSpace, architecture, resolve_tasks
from .envs import EvalJob, EvalSettings, EvaluatorPool
from .envs.metaworld_env import episode_seeds
from .runlog import RunLog

CHECKPOINT_NAME = "checkpoint"


@dataclass
class RunConfig:
    """One experiment: tasks, evaluation, algorithm, I/O."""

    tasks: list[str] = field(default_factory=lambda: resolve_tasks("MT10"))
    """Task names (a suite name or comma list is accepted by :func:`make_run_config`)."""
    shared_layers: int | None = None
    """phi_sh; None shares every layer position."""
    algorithm: AMFEAConfig = field(default_factory=AMFEAConfig)
    evaluation: EvalSettings = field(default_factory=EvalSettings)
    workers: int | None = None
    """Evaluator processes; None = one per core, 0 = evaluate in this process."""
    fast_env: bool = True
    """Step Metaworld through :mod:`amfea_ros.envs.fast` (same results as stock, faster); False: stock classes."""
    output_dir: str = "runs/latest"
    checkpoint_every: int = 10
    """Checkpoint every N generations (and always at the end)."""
    resume: bool = False
    """Continue from ``output_dir``'s checkpoint when one exists."""

    @property
    def seed(self) -> int:
        return self.evaluation.seed

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["algorithm"] = self.algorithm.to_dict()
        d["evaluation"] = asdict(self.evaluation)
        return d


def build_space(tasks: list[str], shared_layers: int | None) -> UnifiedSpace:
    return UnifiedSpace([architecture(t) for t in tasks], shared_layers=shared_layers)


def new_engine(cfg: RunConfig) -> AMFEA:
    return AMFEA(build_space(cfg.tasks, cfg.shared_layers), cfg.algorithm, seed=cfg.seed, task_names=cfg.tasks)


def start_run(cfg: RunConfig) -> tuple[AMFEA, RunLog]:
    """Create the output directory, record the config, and open the engine and its run log."""
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1))
    log = RunLog(out / "run_log.jsonl")
    return open_engine(cfg, log), log


def open_engine(cfg: RunConfig, log: RunLog) -> AMFEA:
    """A fresh engine, or with ``cfg.resume`` the checkpointed one (its run log cut back to match)."""
    ckpt = Path(cfg.output_dir) / CHECKPOINT_NAME
    if cfg.resume and ckpt.with_suffix(".json").exists():
        engine = AMFEA.load(ckpt)
        if engine.task_names != cfg.tasks:
            raise ValueError(f"checkpoint tasks {engine.task_names} differ from the requested {cfg.tasks}")
        saved, wanted = engine.config.to_dict(), cfg.algorithm.to_dict()
        differ = sorted(k for k in saved if k != "generations" and saved[k] != wanted[k])
        if differ:
            raise ValueError(f"checkpoint settings differ from the requested ones in {differ}; only generations may")
        engine.config = cfg.algorithm  # a resumed run may be extended to more generations
        log.truncate(engine.generation if engine.population is not None else -1)
        return engine
    log.truncate(-1)
    return new_engine(cfg)


def jobs_for(engine: AMFEA, cfg: RunConfig) -> list[EvalJob]:
    """The engine's pending individuals as evaluation jobs (decoded parameters of their own task)."""
    requests = engine.ask()
    if not requests:
        return []
    ev = cfg.evaluation
    seeds = tuple(episode_seeds(ev.seed, requests[0].generation, ev.episodes)) if ev.goals == "random" else None
    archs = engine.space.architectures
    return [
        EvalJob(r.individual_id, cfg.tasks[r.task], archs[r.task], engine.decode(r.individual_id), seeds)
        for r in requests
    ]


def write_best_policies(engine: AMFEA, cfg: RunConfig) -> Path:
    """``best/<k>_<task>.npz`` per task: architecture, activation, flat params, fitness, success, generation."""
    out = Path(cfg.output_dir) / "best"
    out.mkdir(parents=True, exist_ok=True)
    for k, task in enumerate(cfg.tasks):
        b = engine.best(k)
        np.savez(
            out / f"{k:02d}_{task}.npz", task=task, architecture=np.array(engine.space.architectures[k]),
            activation=cfg.evaluation.activation, params=b["params"], fitness=b["fitness"], success=b["success"],
            generation=engine.generation,
        )
    return out


def write_summary(engine: AMFEA, cfg: RunConfig, **extra) -> dict:
    """Write the best policies and ``summary.json`` of a finished run; returns the summary."""
    best_dir = write_best_policies(engine, cfg)
    bests = [engine.best(k) for k in range(engine.num_tasks)]
    summary = {
        "generations": engine.generation,
        "tasks": cfg.tasks,
        "best_fitness": [b["fitness"] for b in bests],
        "best_success": [b["success"] for b in bests],
        "mean_best_success": float(np.mean([b["success"] for b in bests])),
        "env_steps_total": engine.env_steps_total,
        "output_dir": str(cfg.output_dir),
        "run_log": str(Path(cfg.output_dir) / "run_log.jsonl"),
        "best_policies": str(best_dir),
        **extra,
    }
    (Path(cfg.output_dir) / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def run(cfg: RunConfig, *, progress=None) -> dict:
    """Run to ``cfg.algorithm.generations`` (or resume and finish). Returns the summary also written to disk."""
    engine, log = start_run(cfg)
    out = Path(cfg.output_dir)
    start = time.perf_counter()
    with EvaluatorPool(cfg.evaluation, cfg.workers, fast=cfg.fast_env) as pool:
        while not engine.done:
            t0 = time.perf_counter()
            jobs = jobs_for(engine, cfg)  # builds the offspring (operators) on first ask of a generation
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
                log.append(record)
                g = record["generation"]
                if g % cfg.checkpoint_every == 0 or engine.done:
                    engine.save(out / CHECKPOINT_NAME)
                if progress is not None:
                    progress(record)
    return write_summary(engine, cfg)


def config_from_settings(s: dict) -> RunConfig:
    """A RunConfig from flat settings named as the evolver's ROS parameters (``tasks``, ``pop_per_task``, ...).

    ``shared_layers`` and ``early_success_bonus`` may be None or negative (off / default), ``init_weight_scale``
    <= 0 draws genes over the whole box.
    """

    def off_if_negative(value):
        return None if value is None or value < 0 else value

    algo = AMFEAConfig(
        pop_per_task=s["pop_per_task"], generations=s["generations"], variant=s["variant"],
        sbx_variant=s["sbx_variant"], init_weight_scale=None if s["init_weight_scale"] <= 0 else s["init_weight_scale"],
    )
    evaluation = EvalSettings(
        episodes=s["episodes"], steps=s["steps"], goals=s["goals"], seed=s["seed"], activation=s["activation"],
        early_success_bonus=off_if_negative(s["early_success_bonus"]),
    )
    return RunConfig(
        tasks=resolve_tasks(s["tasks"]), shared_layers=off_if_negative(s["shared_layers"]), algorithm=algo,
        evaluation=evaluation, workers=s.get("workers"), fast_env=not s.get("stock_env", False),
        output_dir=s["output_dir"],
        checkpoint_every=s["checkpoint_every"], resume=s["resume"],
    )


def make_run_config(args: argparse.Namespace) -> RunConfig:
    settings = vars(args).copy()
    settings["output_dir"] = settings.pop("out")
    return config_from_settings(settings)


def add_run_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The common experiment flags (shared by this CLI and bringup)."""
    p.add_argument("--tasks", default="MT10", help="MT10, MT50, or a comma list of task names (duplicates allowed)")
    p.add_argument("--goals", default="fixed", choices=["fixed", "random"], help="MT-10 (fixed) or MT-10-R (random)")
    p.add_argument("--pop-per-task", type=int, default=60, help="P_k")
    p.add_argument("--generations", type=int, default=100, help="maxGen")
    p.add_argument("--episodes", type=int, default=1, help="E, episodes per evaluation")
    p.add_argument("--steps", type=int, default=150, help="S, steps per episode")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", default="adaptive", help="adaptive | no_transfer | full_transfer | mfea | improved")
    p.add_argument("--sbx-variant", default="authors", choices=["authors", "textbook"])
    p.add_argument("--init-weight-scale", type=float, default=0.1, help="initial weights in +-this; <=0: whole box")
    p.add_argument("--shared-layers", type=int, default=None, help="phi_sh (default: every layer position)")
    p.add_argument("--activation", default="tanh", choices=["tanh", "relu"])
    p.add_argument("--early-success-bonus", type=float, default=None,
                   help="end episodes on success, add this per step not run (e.g. 10)")
    p.add_argument("--out", default="runs/latest", help="output directory")
    p.add_argument("--checkpoint-every", type=int, default=10)
    p.add_argument("--resume", action="store_true", help="continue from the output directory's checkpoint")
    return p


def print_progress(record: dict) -> None:
    succ = " ".join(f"{s:.0f}" for s in record["best_success"])
    print(f"gen {record['generation']:4d}  mean best success {np.mean(record['best_success']):.2f}  [{succ}]  "
          f"eval {record['eval_time']:.1f}s  train {record['train_time']:.2f}s", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = add_run_arguments(argparse.ArgumentParser(description="Run A-MFEA-RL on Metaworld (no ROS)."))
    parser.add_argument("--workers", type=int, default=None, help="evaluator processes (default: one per core)")
    parser.add_argument("--stock-env", action="store_true", help="step stock Metaworld instead of the fast path")
    cfg = make_run_config(parser.parse_args(argv))
    summary = run(cfg, progress=print_progress)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
