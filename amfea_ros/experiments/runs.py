"""Running an experiment's runs through the runner, summarising them, and the docs they feed.

Runs go into ``<root>/<experiment>/<budget>/<run>/``; a run already complete there is not run again, an
interrupted one resumes from its checkpoint. ``report`` writes the summaries (CSV/JSON) into ``docs/results/`` and
the figures into ``docs/figures/<experiment>_<budget>/``; :func:`regenerate` rewrites docs/results.md's tables."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..orchestration.rundir import COMPARED, NOT_COMPARED, setting_differences
from ..runlog import RunPaths, read_records
from ..settings import PRESETS, RANDOMIZED_GOALS, RUN_SECTIONS, SPECS, Settings
from ..tools import docblocks
from . import analyses, diagnostics, tables
from .catalogue import BUDGETS, EXPERIMENTS, Budget, Run


def run_dir(root: Path, experiment: str, budget: str, run: Run) -> Path:
    return root / experiment / budget / run.name


def settings_of(run: Run, budget: Budget, out: Path, workers: int) -> dict[str, Any]:
    """The settings a run runs with: its preset, then the budget, then its own overrides; then where it is written
    (``out``, resumed if interrupted) and the runner's ``workers``."""
    values = {**(PRESETS[run.preset] if run.preset else {}), "preset": run.preset or "demo"}
    goals = run.settings.get("goals", values.get("goals", SPECS["goals"].default))
    values.update(pop_per_task=budget.pop_per_task, generations=budget.generations // run.generations_divisor,
                  steps=budget.steps, episodes=budget.random_episodes if goals in RANDOMIZED_GOALS else budget.episodes,
                  held_out_episodes=budget.held_out_episodes, held_out_every=budget.held_out_every)
    values.update(run.settings)
    values.update(output_dir=str(out), checkpoint_every=10, resume=True, workers=workers)
    return values


def as_run_today(config: dict) -> dict:
    """A recorded config.json's run-defining sections, read as today's settings mean them: runs made before the SBX
    operator was corrected (their config has no ``rmp_update``, which came with the correction) ran the
    two-spread operator, then called ``authors`` and now ``independent``, with the symmetric RMP update."""
    config = {k: config[k] for k in RUN_SECTIONS if k in config}
    algorithm = config.get("algorithm", {})
    if "rmp_update" not in algorithm and algorithm.get("sbx_variant") == "authors":
        config["algorithm"] = {**algorithm, "sbx_variant": "independent", "rmp_update": "symmetric"}
    return config


RECORDED_NULL = {"mutation_prob": 0.0, "early_success_bonus": 0.0}
"""Settings that older versions recorded as null for what is now 0.0 (1/D mutation; no bonus)."""


def differences(config: dict, run: Run, budget: Budget, *, resumable: bool = False) -> list[str]:
    """Where a recorded config (config.json, or a summary's ``config``) differs from what ``run`` runs today at
    ``budget``: every results setting it recorded (those it predates are not compared), as "name: recorded x,
    runs y". ``resumable``: leave out what a resume may change (the generations: a run may be extended)."""
    now = Settings.from_flat(settings_of(run, budget, Path("."), 0)).flat()
    recorded = {name: RECORDED_NULL.get(name, value) if value is None else value
                for values in as_run_today(config).values() for name, value in values.items()}
    return setting_differences(recorded, now, COMPARED - NOT_COMPARED if resumable else COMPARED, "runs")


def folder_differences(out: Path, run: Run, budget: Budget) -> list[str]:
    """:func:`differences` of the run recorded in ``out`` (none if it holds no run yet)."""
    config = RunPaths(out).config
    return differences(json.loads(config.read_text()), run, budget, resumable=True) if config.exists() else []


def complete(out: Path, run: Run, budget: Budget, differ: list[str] | None = None) -> bool:
    """Whether ``out`` holds ``run`` finished: its generations recorded, with the settings it runs today
    (``differ``: its :func:`folder_differences`, where the caller has them)."""
    log = RunPaths(out).log
    records = read_records(log) if log.exists() else []
    generations = Settings.from_flat(settings_of(run, budget, out, 0)).algorithm.generations
    if differ is None:
        differ = folder_differences(out, run, budget)
    return bool(records) and records[-1]["generation"] >= generations and not differ


def execute(name: str, budget_name: str, root: Path, workers: int, only: list[str] | None = None) -> int:
    """Run the experiment's runs that are not complete, in order; a run that does not end well (interrupted,
    refused, failed) ends the experiment: its exit status is returned (0: every run complete)."""
    from ..runner import run_command

    experiment, budget = EXPERIMENTS[name], BUDGETS[budget_name]
    for run in experiment.runs:
        if only and run.name not in only:
            continue
        out = run_dir(root, name, budget_name, run)
        label = f"{name}/{budget_name}/{run.name}"
        if complete(out, run, budget):
            print(f"{label}: complete, skipped", flush=True)
            continue
        start = time.perf_counter()
        print(f"{label}: running", flush=True)
        # every setting given: a resumed folder recorded with other settings is refused (exit 2), naming them
        code = run_command(Settings.from_flat(settings_of(run, budget, out, workers)), given=None)
        print(f"{label}: {time.perf_counter() - start:.0f} s", flush=True)
        if code:
            print(f"{label}: exit {code}; the experiment stops here (run it again to go on)", flush=True)
            return code
    return 0


def run_summary(out: Path) -> dict | None:
    """A run folder's summary for the docs (None while its log holds no generation yet)."""
    records = read_records(RunPaths(out).log)
    if not records:
        return None
    last = records[-1]
    config = json.loads(RunPaths(out).config.read_text())
    seconds = np.cumsum([r["eval_time"] + r["train_time"] for r in records])
    return {
        "tasks": last["tasks"], "generations": last["generation"], "env_steps": last["env_steps_total"],
        "best_success": last["best_success"], "best_fitness": last["best_fitness"],
        "mean_best_success": float(np.mean(last["best_success"])),
        "wall_s": float(seconds[-1]),  # evolution time, start-up aside
        "train_time": float(np.median([r["train_time"] for r in records[1:]] or [0.0])),
        "eval_time": float(np.median([r["eval_time"] for r in records[1:]] or [0.0])),
        "first_full_success_generation": next((r["generation"] for r in records if min(r["best_success"]) > 0),
                                              None),
        "success_curve": [[r["env_steps_total"], float(np.mean(r["best_success"]))] for r in records],
        "held_out_success": last.get("held_out_success"),
        "held_out_success_per_task": last.get("held_out_success_per_task"),
        "held_out_episodes": last.get("held_out_episodes", 0),
        **({"held_out_success_by_fitness": last["held_out_success_by_fitness"]}  # deployment by validation
           if "held_out_success_by_fitness" in last else {}),
        "held_out_curve": [[r["env_steps_total"], r["held_out_success"], r["held_out_episodes"], float(t)]
                           for r, t in zip(records, seconds) if "held_out_success" in r],
        "config": as_run_today(config),
    }


def report(name: str, budget_name: str, root: Path, docs: Path) -> dict:
    """Summaries of every finished run of the experiment into docs/results, figures into docs/figures, then the
    experiment's analyses. A run whose folder is not under ``root`` keeps the summary already committed for it."""
    experiment, budget = EXPERIMENTS[name], BUDGETS[budget_name]
    results_dir = docs / "results"
    figures_dir = docs / "figures" / f"{name}_{budget_name}"
    results_dir.mkdir(parents=True, exist_ok=True)
    committed_path = results_dir / f"{name}_{budget_name}.json"
    committed = json.loads(committed_path.read_text()) if committed_path.exists() else {}
    summaries, folders = {}, {}
    for run in experiment.runs:
        out = run_dir(root, name, budget_name, run)
        differ = folder_differences(out, run, budget)
        if differ:  # a folder of another run under this name (an earlier definition of it): not this run's result
            print(f"{name}/{budget_name}/{run.name}: {out} was recorded with other settings ({'; '.join(differ)}); "
                  "left out", flush=True)
        summary = None if differ or not RunPaths(out).log.exists() else run_summary(out)
        if summary is not None and not complete(out, run, budget, differ):
            print(f"{name}/{budget_name}/{run.name}: not finished in {out}; left out", flush=True)
            summary = None
        if summary is None:  # no finished run of it here: its folder is gone (another machine, a clone) or running
            if run.name in committed.get("runs", {}):
                summaries[run.name] = committed["runs"][run.name]
            continue
        folders[run.name] = out
        summaries[run.name] = summary
        summary["complete"] = True
        if analyses.can_draw() and (experiment.figure_runs is None or run.name in experiment.figure_runs):
            from ..figures import render

            render(out, figures_dir / run.name, title=f"{name} {budget_name} {run.name}")
    payload = {"experiment": name, "question": experiment.question, "budget": budget_name,
               "budget_settings": vars(budget), "runs": summaries}
    context = analyses.Context(name, budget_name, folders, figures_dir, committed)
    for analysis in experiment.analyses:
        analysis(context, payload)
    committed_path.write_text(json.dumps(payload, indent=1))
    with open(results_dir / f"{name}_{budget_name}.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["run", "task", "best_success", "best_fitness", "generations", "env_steps", "wall_s"])
        for run_name, s in summaries.items():
            for task, succ, fit in zip(s["tasks"], s["best_success"], s["best_fitness"]):
                writer.writerow([run_name, task, succ, round(fit, 2), s["generations"], s["env_steps"],
                                 round(s["wall_s"], 1)])
    return payload


def markdown_tables(budget: str, docs: Path, only: tuple[str, ...] | None = None) -> str:
    """The tables of docs/results.md at ``budget``, from the summaries ``report`` wrote: the experiments of
    ``only`` (every experiment if None) in catalogue order, after the budgets and commands tables where ``only``
    names them."""
    def load(name: str) -> dict | None:
        path = docs / "results" / f"{name}_{budget}.json"
        return json.loads(path.read_text()) if path.exists() else None

    out = []
    if only is not None and "budgets" in only:
        out.append(tables.budgets(BUDGETS))
    if only is not None and "commands" in only:
        out.append(tables.commands(EXPERIMENTS, budget, docs))
    for name, experiment in EXPERIMENTS.items():
        if experiment.render is None or (only is not None and name not in only):
            continue
        payload = load(name)
        text = experiment.render(payload, budget, load) if payload else None
        if text is not None:
            out.append(text)
    for name, render in diagnostics.RENDER.items():
        if only is not None and name in only and (payload := load(name)):
            out.append(render(payload, load))
    return "\n".join(out)


def regenerate(text: str, docs: Path) -> str:
    """``text`` with every ``<!-- tables:<budget>[:<experiment>,...] -->`` block replaced by those tables from the
    committed summaries: what ``tables --write`` writes and tests/test_experiments.py checks."""
    def block(argument: str) -> str:
        budget, _, only = argument.partition(":")
        return f"\n{markdown_tables(budget, docs, tuple(only.split(',')) if only else None)}\n"

    return docblocks.rewrite(text, "tables", block)
