"""The research questions of the paper as experiments: a config per (experiment, budget) and one command each.

    python -m amfea_ros.experiments list
    python -m amfea_ros.experiments run rq4 --budget smoke            # runs, then writes tables and figures
    python -m amfea_ros.experiments report rq4 --budget smoke         # tables and figures again from finished runs

Runs go through the runner (``python -m amfea_ros.runner``: the engine, the evaluation code and the worker pool the
evaluator nodes use) into ``runs/experiments/<experiment>/<budget>/<run>/``; a run already complete there is not run
again, an interrupted one resumes from its checkpoint. ``report`` writes the small summaries (CSV/JSON) into
``docs/results/`` and the figures into ``docs/figures/<experiment>_<budget>/``; docs/results.md quotes them.

Budgets (P_k individuals per task, generations, S steps, E episodes):

- ``tiny`` — seconds: what the test suite runs of the ladder;
- ``smoke`` — minutes on 2 cores: P_k 10, 30 generations, S 150, E 1 (3 with random goals);
- ``laptop`` — the ≤ 2-hour run: P_k 30, 300 generations, S 200, E 1 (about 30 min per run on 2 cores);
- ``paper`` — Table II: P_k 60, 1000 generations (600 for RQ1), E 300; S 200 from the authors' code — for a cluster.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .runlog import read_records
from .settings import add_arguments

RQ1_TASKS = ["reach-v3", "drawer-close-v3", "button-press-v3", "door-open-v3", "window-close-v3"] * 2
VARIANT_ORDER = ("adaptive", "no_transfer", "full_transfer", "mfea", "improved")


@dataclass(frozen=True)
class Budget:
    pop_per_task: int
    generations: int
    steps: int
    episodes: int
    random_episodes: int
    held_out_episodes: int = 50
    """Episodes per task of the final held-out evaluation (Metaworld's protocol)."""
    held_out_every: int = 10


BUDGETS = {
    "tiny": Budget(4, 3, 40, 1, 2, held_out_episodes=1, held_out_every=0),  # what the test suite runs
    "smoke": Budget(10, 30, 150, 1, 3),
    "demo": Budget(10, 60, 150, 1, 3, held_out_every=20),  # bringup's default run
    "laptop": Budget(30, 300, 200, 1, 3, held_out_every=25),
    "paper": Budget(60, 1000, 200, 300, 300, held_out_every=50),
}


@dataclass(frozen=True)
class Run:
    name: str
    tasks: str
    goals: str = "fixed"
    variant: str = "adaptive"
    seed: int = 0
    early_success_bonus: float = 0.0
    rmp_update: str | None = None  # None: the default's (or the preset's)
    preset: str | None = None  # a settings preset (amfea_ros/settings.py), applied before the run's own values
    pop_per_task: int | None = None  # overrides of the budget
    generations: int | None = None
    episodes: int | None = None
    held_out_every: int | None = None  # 0: the final held-out evaluation only
    flags: tuple[str, ...] = ()  # further runner flags, after all of the above


@dataclass(frozen=True)
class Experiment:
    name: str
    question: str
    runs: tuple[Run, ...] = field(default_factory=tuple)
    figure_runs: tuple[str, ...] | None = None
    """Runs whose figures ``report`` renders into docs/ (None: all); the others keep theirs in their run folder."""


def _rq4_runs(seeds=(0, 1, 2)) -> tuple[Run, ...]:
    return tuple(Run(f"{v}_s{s}", "MT10", variant=v, seed=s) for v in VARIANT_ORDER for s in seeds)


RANDOM = {"goals": "random", "generations": -2, "episodes": 1}
"""Randomized goals at the env-step budget of a fixed-goal run: survivors are re-evaluated with the offspring
(docs/algorithm.md), so each generation costs twice the steps and the run has half the generations; E = 1."""
TANH = {"flags": ("--activation", "tanh", "--init-weight-scale", "0.1")}
"""The tanh network with genes drawn near the box centre (± 0.1), pinned in the randomized-goal comparisons whose
runs use it, so that they keep their meaning whatever the defaults."""
FINAL = {"held_out_every": 0}
"""Only the final held-out evaluation (50 episodes per task): for the many-seed comparisons, where the cheaper
intermediate ones would cost half a smoke run."""


def _rq4r_runs(seeds=range(5)) -> tuple[Run, ...]:
    """Seed-major, so that an interrupted experiment still has every variant at the seeds it reached; the
    reference-update runs of adaptive, then of improved (the variants that learn the RMP), after all of those. The
    RMP update and the network are pinned, so that the runs keep their meaning whatever the defaults."""
    runs = [Run(f"{v}_s{s}", "MT10", variant=v, seed=s, rmp_update="symmetric", **RANDOM, **FINAL, **TANH)
            for s in seeds for v in VARIANT_ORDER]
    runs += [Run(f"adaptive_reference_s{s}", "MT10", seed=s, rmp_update="reference", **RANDOM, **FINAL, **TANH)
             for s in seeds]
    runs += [Run(f"improved_reference_s{s}", "MT10", variant="improved", seed=s, rmp_update="reference", **RANDOM,
                 **FINAL, **TANH) for s in seeds]
    return tuple(runs)


def _rq1r_runs(seeds=range(5)) -> tuple[Run, ...]:
    return tuple(Run(f"twins{'_reference' if u == 'reference' else ''}_s{s}", ",".join(RQ1_TASKS), seed=s,
                     rmp_update=u, **RANDOM, **FINAL, **TANH) for s in seeds for u in ("symmetric", "reference"))


def _network_runs(seeds=range(5)) -> tuple[Run, ...]:
    """``tanh``: the tanh network with genes near the box centre and the symmetric RMP update (pinned);
    ``reference``: ``--preset reference``, the authors' network and search; ``reference_centre``: the same with the
    genes near the box centre (± 0.1), after those."""
    runs = [Run(f"{name}_s{s}", "MT10", seed=s, **kw, **RANDOM, **FINAL) for s in seeds
            for name, kw in (("tanh", {"rmp_update": "symmetric", **TANH}), ("reference", {"preset": "reference"}))]
    runs += [Run(f"reference_centre_s{s}", "MT10", seed=s, preset="reference", flags=("--init-weight-scale", "0.1"),
                 **RANDOM, **FINAL) for s in seeds]
    return tuple(runs)


def _init_runs(seeds=range(4)) -> tuple[Run, ...]:
    """Every setting of the comparison pinned, whatever the defaults."""
    box, centre = ("--init-weight-scale", "0"), ("--init-weight-scale", "0.1")
    relu, tanh = ("--activation", "relu_linear"), ("--activation", "tanh")
    return tuple(Run(f"{name}_s{s}", "reach-v3", seed=s, pop_per_task=16, generations=20, flags=flags, **FINAL)
                 for s in seeds for name, flags in (("box", (*relu, *box)), ("centre", (*relu, *centre)),
                                                     ("tanh_box", (*tanh, *box)), ("tanh_centre", (*tanh, *centre))))


def _levers_runs(seeds=range(3)) -> tuple[Run, ...]:
    """Sample-efficiency levers at bringup's default demo budget (MT10, fixed goals), each against the defaults on the
    same seeds, seed-major so that an interrupted experiment has every lever at the seeds it reached. The defaults
    the levers start from are pinned (``--preset reference``) so that the runs keep their meaning."""
    levers = (("default", {}),
              ("bonus", {"early_success_bonus": 10.0}),
              ("improved", {"variant": "improved"}),
              ("pop20", {"pop_per_task": 20, "generations": -2}),  # equal env steps: twice P_k, half the generations
              ("pop5", {"pop_per_task": 5, "generations": 120}),
              ("random", {"goals": "random", "generations": -2, "episodes": 1}),  # survivors re-evaluated: half
              ("mutation100", {"flags": ("--mutation-prob", "0.001")}),
              ("random_keep", {"goals": "random", "episodes": 1, "flags": ("--no-reevaluate-survivors",)}),
              ("authors_bonus", {"early_success_bonus": 0.75, "flags": ("--early-success-bonus-form", "authors")}),
              ("obs_norm", {"flags": ("--obs-norm", "rollout")}))
    runs = [Run(f"{name}_s{s}", "MT10", seed=s, preset="reference", **kw, **FINAL)
            for s in seeds for name, kw in levers]
    # the kept lever against the defaults on two more seeds: the five-seed confirmation of --preset efficient
    runs += [Run(f"{name}_s{s}", "MT10", seed=s, preset="reference", **kw, **FINAL)
             for s in (3, 4) for name, kw in levers if name in ("default", "bonus")]
    return tuple(runs)


EXPERIMENTS = {
    "rq1": Experiment("rq1", "RQ1: five tasks twice each (K = 10): which tasks help which, per layer",
                      (Run("twins", ",".join(RQ1_TASKS)),)),
    "rq2": Experiment("rq2", "RQ2: MT10 with fixed goals and with goals randomized every generation (MT-10-R)",
                      (Run("mt10_fixed", "MT10"), Run("mt10_random", "MT10", goals="random"))),
    "rq3": Experiment("rq3", "RQ3: MT50 at a reduced budget",
                      (Run("mt50", "MT50", pop_per_task=4, generations=20),)),
    "rq4": Experiment("rq4", "RQ4: adaptive vs no transfer vs full transfer vs MFEA (rmp 0.3) vs improved, "
                             "equal env-step budget, 3 seeds", _rq4_runs(), tuple(f"{v}_s0" for v in VARIANT_ORDER)),
    "rq5": Experiment("rq5", "RQ5: train_time vs eval_time per generation for one task, MT10 and MT50",
                      (Run("single", "reach-v3"), Run("mt10", "MT10"),
                       Run("mt50", "MT50", pop_per_task=4, generations=10)), ()),
    "rq1r": Experiment("rq1r", "RQ1 on randomized goals (as the paper's Table III): five tasks twice each, both "
                               "RMP updates, 5 seeds: do the learned RMP and the transfers favour twin pairs?",
                       _rq1r_runs(), ("twins_s0", "twins_reference_s0")),
    "rq4r": Experiment("rq4r", "RQ4 on randomized goals (MT-10-R, as the paper's Table VI), held-out success: "
                               "the variants at an equal env-step budget, adaptive under both RMP updates, "
                               "5 seeds", _rq4r_runs(), ()),
    "network": Experiment("network", "The tanh network and search (genes near the box centre, symmetric RMP "
                                     "update) against the authors' (--preset reference: ReLU hidden, linear "
                                     "output clipped, genes uniform over the box, directional RMP update), "
                                     "randomized goals, held-out success, 5 seeds", _network_runs(), ()),
    "init": Experiment("init", "Initial genes on one task at a small budget: reach-v3 with a fixed goal, P_k 16, 20 "
                               "generations, genes uniform over the box (the default) against near its centre (± 0.1), "
                               "for both networks, 4 seeds", _init_runs(), ()),
    "levers": Experiment("levers", "Sample-efficiency levers at the default demo budget (MT10, fixed goals, P_k 10, "
                                   "60 generations, S 150), held-out success, 3 seeds: the early-success bonus, the "
                                   "improved variant, population size against generations at equal env steps",
                         _levers_runs(), ()),
    "ladder": Experiment("ladder", "Budget ladder: MT10 fixed goals, return fitness and early-success bonus",
                         (Run("return", "MT10"), Run("bonus", "MT10", early_success_bonus=10.0))),
    "generalization": Experiment(
        "generalization", "Held-out success (Metaworld's own evaluation) of what a run produces, at an equal "
        "env-step budget: fixed goals (MT-10) against randomized goals with survivors re-evaluated (MT-10-R, E = 1, "
        "half the generations since each evaluates P twice), and ideas beyond the paper",
        (Run("fixed", "MT10"), Run("random", "MT10", goals="random", generations=-2, episodes=1),
         Run("random_improved", "MT10", goals="random", variant="improved", generations=-2, episodes=1),
         Run("random_bonus", "MT10", goals="random", early_success_bonus=10.0, generations=-2, episodes=1),
         Run("random_improved_bonus", "MT10", goals="random", variant="improved", early_success_bonus=10.0,
             generations=-2, episodes=1),
         Run("random_improved_s1", "MT10", goals="random", variant="improved", generations=-2, episodes=1, seed=1),
         *(Run(f"fixed_s{s}", "MT10", seed=s) for s in range(1, 5)),
         *(Run(f"random_s{s}", "MT10", goals="random", generations=-2, episodes=1, seed=s) for s in range(1, 5)),
         # bringup's default demo under the authors' network and search (the defaults since the network experiment)
         *(Run(f"fixed_reference{f'_s{s}' if s else ''}", "MT10", seed=s, preset="reference", **FINAL)
           for s in range(5)),
         # the faithful algorithm (--preset reference), the same with the early-success bonus (the levers' best at
         # the demo budget) and --preset efficient on MT-10-R, at the laptop budget
         Run("reference_s0", "MT10", goals="random", generations=-2, episodes=1, preset="reference"),
         Run("reference_bonus_s0", "MT10", goals="random", generations=-2, episodes=1, preset="reference",
             early_success_bonus=10.0),
         *(Run(f"efficient_s{s}", "MT10", goals="random", generations=-2, episodes=1, seed=s, preset="efficient",
               variant="improved", early_success_bonus=10.0) for s in range(3))),
        ("fixed", "random", "random_improved", "random_bonus", "random_improved_bonus", "fixed_reference")),
}
"""A negative ``generations`` of a run divides the budget's generations by its absolute value."""


def run_dir(root: Path, experiment: str, budget: str, run: Run) -> Path:
    return root / experiment / budget / run.name


def generations(run: Run, budget: Budget) -> int:
    if run.generations is not None and run.generations < 0:
        return budget.generations // -run.generations
    return run.generations or budget.generations


def run_args(run: Run, budget: Budget, out: Path, workers: int) -> list[str]:
    episodes = run.episodes or (budget.random_episodes if run.goals == "random" else budget.episodes)
    args = ["--tasks", run.tasks, "--goals", run.goals, "--variant", run.variant, "--seed", str(run.seed),
            "--pop-per-task", str(run.pop_per_task or budget.pop_per_task),
            "--generations", str(generations(run, budget)), "--steps", str(budget.steps),
            "--episodes", str(episodes), "--early-success-bonus", str(run.early_success_bonus),
            *(["--rmp-update", run.rmp_update] if run.rmp_update else []),
            *(["--preset", run.preset] if run.preset else []),
            "--held-out-episodes", str(budget.held_out_episodes), "--held-out-every",
            str(budget.held_out_every if run.held_out_every is None else run.held_out_every),
            "--output-dir", str(out), "--checkpoint-every", "10", "--resume", "--workers", str(workers),
            *run.flags]
    return args


def complete(out: Path, run: Run, budget: Budget) -> bool:
    records = read_records(out / "run_log.jsonl") if (out / "run_log.jsonl").exists() else []
    return bool(records) and records[-1]["generation"] >= generations(run, budget)


def execute(name: str, budget_name: str, root: Path, workers: int, only: list[str] | None = None) -> int:
    """Run the experiment's runs that are not complete, in order; a run that does not end well (interrupted,
    refused, failed) ends the experiment: its exit status is returned (0: every run complete)."""
    from .runner import main as runner_main

    experiment, budget = EXPERIMENTS[name], BUDGETS[budget_name]
    for run in experiment.runs:
        if only and run.name not in only:
            continue
        out = run_dir(root, name, budget_name, run)
        if complete(out, run, budget):
            print(f"{name}/{budget_name}/{run.name}: complete, skipped", flush=True)
            continue
        start = time.perf_counter()
        print(f"{name}/{budget_name}/{run.name}: running", flush=True)
        code = runner_main(run_args(run, budget, out, workers))
        print(f"{name}/{budget_name}/{run.name}: {time.perf_counter() - start:.0f} s", flush=True)
        if code:
            print(f"{name}/{budget_name}/{run.name}: exit {code}; the experiment stops here (run it again to go on)",
                  flush=True)
            return code
    return 0


def run_summary(out: Path) -> dict:
    records = read_records(out / "run_log.jsonl")
    last = records[-1]
    config = json.loads((out / "config.json").read_text())
    return {
        "tasks": last["tasks"], "generations": last["generation"], "env_steps": last["env_steps_total"],
        "best_success": last["best_success"], "best_fitness": last["best_fitness"],
        "mean_best_success": float(np.mean(last["best_success"])),
        "wall_s": float(sum(r["eval_time"] + r["train_time"] for r in records)),  # evolution time, start-up aside
        "train_time": float(np.median([r["train_time"] for r in records[1:]] or [0.0])),
        "eval_time": float(np.median([r["eval_time"] for r in records[1:]] or [0.0])),
        "first_full_success_generation": next((r["generation"] for r in records if min(r["best_success"]) > 0),
                                              None),
        "success_curve": [[r["env_steps_total"], float(np.mean(r["best_success"]))] for r in records],
        "held_out_success": last.get("held_out_success"),
        "held_out_success_per_task": last.get("held_out_success_per_task"),
        "held_out_episodes": last.get("held_out_episodes", 0),
        "held_out_curve": [[r["env_steps_total"], r["held_out_success"], r["held_out_episodes"], float(seconds)]
                           for r, seconds in zip(records, np.cumsum([r["eval_time"] + r["train_time"]
                                                                     for r in records]))
                           if "held_out_success" in r],
        "config": relabel({k: config[k] for k in ("run", "space", "algorithm", "evaluation") if k in config}),
    }


def relabel(config: dict) -> dict:
    """Runs made before the SBX operator was corrected (their config has no ``rmp_update``, which came with the
    correction) ran the two-spread operator, then called ``authors`` and now ``independent``."""
    algorithm = config.get("algorithm", {})
    if "rmp_update" not in algorithm and algorithm.get("sbx_variant") == "authors":
        config = {**config, "algorithm": {**algorithm, "sbx_variant": "independent", "rmp_update": "symmetric"}}
    return config


def report(name: str, budget_name: str, root: Path, docs: Path) -> dict:
    """Summaries of every finished run of the experiment into docs/results, figures into docs/figures. A run whose
    folder is not under ``root`` keeps the summary already committed for it."""
    experiment, budget = EXPERIMENTS[name], BUDGETS[budget_name]
    results_dir, figures_dir = docs / "results", docs / "figures" / f"{name}_{budget_name}"
    results_dir.mkdir(parents=True, exist_ok=True)
    committed_path = results_dir / f"{name}_{budget_name}.json"
    committed = json.loads(committed_path.read_text())["runs"] if committed_path.exists() else {}
    summaries = {}
    for run in experiment.runs:
        out = run_dir(root, name, budget_name, run)
        if not (out / "run_log.jsonl").exists():
            if run.name in committed:  # its folder is gone (another machine, an earlier clone): its summary stays
                summaries[run.name] = committed[run.name]
            continue
        summaries[run.name] = run_summary(out)
        summaries[run.name]["complete"] = complete(out, run, budget)
        if experiment.figure_runs is not None and run.name not in experiment.figure_runs:
            continue
        try:
            from .figures import render

            render(out, figures_dir / run.name, title=f"{name} {budget_name} {run.name}")
        except ImportError:
            pass
    payload = {"experiment": name, "question": experiment.question, "budget": budget_name,
               "budget_settings": vars(budget), "runs": summaries}
    (results_dir / f"{name}_{budget_name}.json").write_text(json.dumps(payload, indent=1))
    with open(results_dir / f"{name}_{budget_name}.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["run", "task", "best_success", "best_fitness", "generations", "env_steps", "wall_s"])
        for run_name, s in summaries.items():
            for task, succ, fit in zip(s["tasks"], s["best_success"], s["best_fitness"]):
                writer.writerow([run_name, task, succ, round(fit, 2), s["generations"], s["env_steps"],
                                 round(s["wall_s"], 1)])
    if name in ("rq4", "rq4r", "network", "init", "levers"):
        payload["table"] = rq4_table(summaries)
    if name == "generalization" and summaries:
        try:
            from .figures import held_out_curves

            figures_dir.mkdir(parents=True, exist_ok=True)
            held_out_curves({n: s["held_out_curve"] for n, s in summaries.items() if _seed0(n)},
                            figures_dir / "held_out_curve.png", f"{name} {budget_name}: held-out success")
        except ImportError:
            pass
    if name in ("rq1", "rq1r"):
        payload["twin_separation"] = {n: twin_separation(run_dir(root, name, budget_name, r))
                                      for r in experiment.runs for n in [r.name] if n in summaries}
        if name == "rq1r" and payload["twin_separation"]:
            try:
                from .figures import twin_separation as twin_figure

                figures_dir.mkdir(parents=True, exist_ok=True)
                twin_figure(_by_group(payload["twin_separation"]), figures_dir / "twin_separation.png",
                            f"{name} {budget_name}: twin pairs against the other pairs, one line per seed")
            except ImportError:
                pass
    (results_dir / f"{name}_{budget_name}.json").write_text(json.dumps(payload, indent=1))
    return payload


def _seed0(run_name: str) -> bool:
    """A run of seed 0: no ``_s<k>`` suffix, or ``_s0``."""
    return not re.search(r"_s[1-9]\d*$", run_name)


def _group(run_name: str) -> str:
    return re.sub(r"_s\d+$", "", run_name)


def _by_group(by_run: dict[str, dict]) -> dict[str, list[dict]]:
    """Per-run values gathered by group of runs (the run name without its ``_s<seed>``), in order of appearance."""
    groups: dict[str, list[dict]] = {}
    for name, value in by_run.items():
        groups.setdefault(_group(name), []).append(value)
    return groups


def _spread(values) -> tuple[float, float]:
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1)) if values.size > 1 else 0.0


def rq4_table(summaries: dict) -> list[dict]:
    """One row per group of runs (the run name without its ``_s<seed>``), in the order the groups first appear:
    training success, and held-out success where the runs measured it, as mean and sample std over seeds."""
    groups: dict[str, list[dict]] = {}
    for run_name, summary in summaries.items():
        if summary.get("complete", True):
            groups.setdefault(_group(run_name), []).append(summary)
    rows = []
    for group, runs in groups.items():
        train = [s["mean_best_success"] for s in runs]
        held = [s["held_out_success"] for s in runs if s.get("held_out_success") is not None]
        mean, std = _spread(train)
        row = {"variant": runs[0]["config"]["algorithm"]["variant"], "group": group, "seeds": len(runs),
               "rmp_update": runs[0]["config"]["algorithm"].get("rmp_update", "symmetric"),
               "mean": mean, "std": std, "min": float(min(train)), "max": float(max(train)),
               "env_steps": int(np.mean([s["env_steps"] for s in runs]))}
        if len(held) == len(runs):
            row["held_out_mean"], row["held_out_std"] = _spread(held)
            row["held_out_min"], row["held_out_max"] = float(min(held)), float(max(held))
        rows.append(row)
    return rows


def twin_separation(out: Path) -> dict:
    """Do the twins of RQ1 (task i and task i + K/2 are the same task) find each other? From a run's log: the final
    RMP per layer averaged over twin pairs and over the other off-diagonal pairs, and the share of crossovers that
    improved the child (summed over the run), for twin pairs and for the others."""
    records = read_records(out / "run_log.jsonl")
    k = len(records[-1]["tasks"])
    half = k // 2
    twin = np.zeros((k, k), dtype=bool)
    twin[np.arange(half), np.arange(half) + half] = twin[np.arange(half) + half, np.arange(half)] = True
    other = ~twin & ~np.eye(k, dtype=bool)
    rmp = np.asarray(records[-1]["rmp"], dtype=float)
    improved = sum(np.asarray(r["improvements"]) for r in records if "improvements" in r)
    crossed = sum(np.asarray(r["crossovers"]) for r in records if "crossovers" in r)
    rate = {name: float(improved[sel].sum() / max(1, crossed[sel].sum())) for name, sel in
            (("twin", twin), ("other", other))}

    def mean_valid(values: np.ndarray):  # entries beyond either task's depth are 0 and never updated
        valid = values > 0
        return float(values[valid].mean()) if valid.any() else None

    return {"rmp_twin": [mean_valid(rmp[twin][:, layer]) for layer in range(rmp.shape[2])],
            "rmp_other": [mean_valid(rmp[other][:, layer]) for layer in range(rmp.shape[2])],
            "rmp_twin_mean": mean_valid(rmp[twin]), "rmp_other_mean": mean_valid(rmp[other]),
            "improving_rate_twin": rate["twin"], "improving_rate_other": rate["other"],
            "crossovers_twin": int(crossed[twin].sum()), "crossovers_other": int(crossed[other].sum())}


PAPER_TABLE_III = {"reach-v3": (86.3, 86.6), "drawer-close-v3": (100, 100), "button-press-v3": (97.6, 99.3),
                   "door-open-v3": (100, 100), "window-close-v3": (100, 100)}
"""Success (%) of A-MFEA-RL in RQ1, twin #1 and #2 (the paper's Table III)."""
PAPER_TABLE_A1 = {  # A-MFEA-RL (column C): MT-10, MT-10-R
    "reach-v3": (100, 91), "push-v3": (100, 59), "pick-place-v3": (0, 0), "door-open-v3": (100, 100),
    "drawer-open-v3": (100, 99), "drawer-close-v3": (100, 100), "button-press-topdown-v3": (100, 91),
    "peg-insert-side-v3": (0, 0), "window-open-v3": (100, 99), "window-close-v3": (100, 100),
}
"""Success (%) per MT10 task of A-MFEA-RL in the paper's Table A.1. The text's rows are shifted around push and
reach: reach's values (100 / 91) stand on the row labelled push-wall; 91 is the value the printed column average
73.9 needs, and the one in the authors' results file. Averages: 80.0 (MT-10), 73.9 (MT-10-R); MT-50: 60.0,
MT-50-R: 59.7 (tests/test_paper_constants.py checks them against the paper's text)."""
PAPER_AVERAGES_A1 = {"MT-10": 80.0, "MT-10-R": 73.9}
PAPER_TABLE_VI = {"no_transfer": 73.2, "full_transfer": 63.4, "mfea": 63.1, "adaptive": 73.9}
"""Mean success (%) on MT-10-R in the paper's Table VI, as labelled there. The authors' own results file
(results.csv of their repository) has the two fixed-rmp columns the other way round: MT-10-R-FULL1 (rmp 1, full
transfer) 73.2 and MT-10-R-FULL0 (rmp 0, no transfer) 63.4; MFEA 63 (63.1 in the table)."""
AUTHORS_RESULTS_MT10R = {"full_transfer": 73.2, "no_transfer": 63.4, "mfea": 63.0, "adaptive": 73.9}
"""The same averages as the authors' results file labels them."""
PAPER_TABLE_VII = {"single": (0.36, 23.53), "mt10": (4.2, 216.9), "mt50": (19.5, 1036.3)}
"""train_time, eval_time (s per generation) in the paper's Table VII (56 cores, E = 300, S = 200)."""


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.0f}%"


def markdown_tables(budget: str, docs: Path, only: tuple[str, ...] | None = None) -> str:
    """The tables of docs/results.md, from the summaries ``report`` wrote (only those of ``only`` if given)."""
    def load(name, needed_by: str | None = None):  # needed_by: another experiment's table reads this one too
        path = docs / "results" / f"{name}_{budget}.json"
        if only is not None and name not in only and needed_by not in only:
            return None
        return json.loads(path.read_text()) if path.exists() else None

    out = []
    if only is not None and "budgets" in only:
        out.append(budgets_markdown())
    if only is not None and "commands" in only:
        out.append(commands_markdown(budget, docs))
    rq1 = load("rq1")
    if rq1 and "twins" in rq1["runs"]:
        s = rq1["runs"]["twins"]
        out.append(f"### RQ1: success per task, twins ({budget}; paper's Table III beside)\n")
        out.append("| task | twin #1 | twin #2 | paper twin #1 | paper twin #2 |\n|---|---|---|---|---|")
        half = len(s["tasks"]) // 2
        for i, task in enumerate(s["tasks"][:half]):
            p = PAPER_TABLE_III.get(task, (None, None))
            out.append(f"| {task} | {_pct(s['best_success'][i])} | {_pct(s['best_success'][i + half])} | "
                       f"{p[0]}% | {p[1]}% |")
        out.append(f"\n{s['generations']} generations, {s['env_steps']:,} env steps, {s['wall_s']:.0f} s.\n")
    rq2 = load("rq2")
    if rq2:
        runs = rq2["runs"]
        out.append(f"### RQ2: MT10 success per task ({budget}; paper's Table A.1, A-MFEA-RL, beside)\n")
        out.append("| task | MT-10 (ours) | MT-10-R (ours) | MT-10 (paper) | MT-10-R (paper) |\n|---|---|---|---|---|")
        fixed, rnd = runs.get("mt10_fixed"), runs.get("mt10_random")
        tasks = (fixed or rnd)["tasks"]
        for i, task in enumerate(tasks):
            p = PAPER_TABLE_A1.get(task, (None, None))
            out.append(f"| {task} | {_pct(fixed['best_success'][i]) if fixed else '—'} | "
                       f"{_pct(rnd['best_success'][i]) if rnd else '—'} | {p[0]}% | {p[1]}% |")
        out.append(f"| **mean** | {_pct(fixed['mean_best_success']) if fixed else '—'} | "
                   f"{_pct(rnd['mean_best_success']) if rnd else '—'} | 80.0% | 73.9% |")
        for name, s in runs.items():
            out.append(f"\n{name}: {s['generations']} generations, {s['env_steps']:,} env steps, {s['wall_s']:.0f} s.")
        out.append("")
    rq3 = load("rq3")
    if rq3 and "mt50" in rq3["runs"]:
        s = rq3["runs"]["mt50"]
        solved = [t for t, v in zip(s["tasks"], s["best_success"]) if v > 0]
        out.append(f"### RQ3: MT50 ({budget}, reduced)\n")
        out.append(f"Mean best success {_pct(s['mean_best_success'])} (paper, MT-50: 60.0%) after "
                   f"{s['generations']} generations, {s['env_steps']:,} env steps, {s['wall_s']:.0f} s; solved "
                   f"({len(solved)}): {', '.join(t.removesuffix('-v3') for t in solved)}.\n")
    rq4 = load("rq4")
    if rq4 and rq4.get("table"):
        out.append(f"### RQ4: variants at an equal env-step budget ({budget}, MT10 fixed goals; paper's Table VI, "
                   "MT-10-R, beside)\n")
        out.append("| variant | seeds | mean success | ± std | min–max | env steps per run | paper (MT-10-R) |")
        out.append("|---|---|---|---|---|---|---|")
        for r in rq4["table"]:
            paper = PAPER_TABLE_VI.get(r["variant"])
            out.append(f"| {r['variant']} | {r['seeds']} | {_pct(r['mean'])} | {100 * r['std']:.0f} | "
                       f"{_pct(r['min'])}–{_pct(r['max'])} | {r['env_steps']:,} | "
                       f"{'—' if paper is None else f'{paper}%'} |")
        out.append("")
    rq4r = load("rq4r")
    if rq4r and rq4r.get("table"):
        out.append(rq4r_markdown(rq4r, budget))
    network = load("network")
    if network and network.get("table"):
        out.append(network_markdown(network, load("rq4r", needed_by="network"), budget))
    levers = load("levers")
    if levers and levers.get("table"):
        out.append(levers_markdown(levers, budget))
    init = load("init")
    if init and init.get("table"):
        out.append(init_markdown(init, budget))
    rq1r = load("rq1r")
    if rq1r and rq1r.get("twin_separation"):
        out.append(rq1r_markdown(rq1r, budget))
    rq5 = load("rq5")
    if rq5:
        out.append(f"### RQ5: time per generation ({budget}; paper's Table VII beside)\n")
        out.append("| setting | population | train_time s | eval_time s | train/eval | paper train s | paper eval s |")
        out.append("|---|---|---|---|---|---|---|")
        for name, s in rq5["runs"].items():
            p = PAPER_TABLE_VII.get(name, (None, None))
            pop = len(s["tasks"]) * s["config"]["algorithm"]["pop_per_task"]
            out.append(f"| {name} ({len(s['tasks'])} tasks) | {pop} | {s['train_time']:.3f} | {s['eval_time']:.2f} | "
                       f"{100 * s['train_time'] / max(s['eval_time'], 1e-9):.1f}% | {p[0]} | {p[1]} |")
        out.append("")
    gen = load("generalization")
    if gen:
        out.append(f"### Generalization: held-out success by Metaworld's own evaluation ({budget})\n")
        out.append("| run | goals | variant | held-out success | training success | generations | env steps "
                   "(training) | held-out episodes per task | evolution min | held-out success per 10⁶ env steps | "
                   "held-out success per evolution hour |")
        out.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for name, s in gen["runs"].items():
            ev, bonus = s["config"]["evaluation"], s["config"]["evaluation"]["early_success_bonus"]
            out.append(f"| {name} | {ev['goals']} | {s['config']['algorithm']['variant']}"
                       f"{f' + early-success bonus {bonus:g}' if bonus else ''} | "
                       f"{_pct(s['held_out_success'])} | {_pct(s['mean_best_success'])} | {s['generations']} | "
                       f"{s['env_steps']:,} | {s['held_out_episodes']} | {s['wall_s'] / 60:.0f} | "
                       f"{s['held_out_success'] / (s['env_steps'] / 1e6):.3f} | "
                       f"{s['held_out_success'] / (s['wall_s'] / 3600):.2f} |")
        out.append("")
        seed0 = {n: s for n, s in gen["runs"].items() if _seed0(n) and s.get("held_out_success_per_task")}
        if seed0:
            tasks = next(iter(seed0.values()))["tasks"]
            out.append("Held-out success per task (seed 0):\n")
            out.append("| run | " + " | ".join(t.removesuffix("-v3") for t in tasks) + " |")
            out.append("|---|" + "---|" * len(tasks))
            for name, s in seed0.items():
                out.append(f"| {name} | " + " | ".join(_pct(v) for v in s["held_out_success_per_task"]) + " |")
            out.append("")
        groups = _by_group(gen["runs"])
        out.append("Over seeds (a run without `_s<k>` is seed 0):\n")
        out.append("| runs | seeds | held-out success mean ± std | min–max | training success mean |")
        out.append("|---|---|---|---|---|")
        spreads = {}
        for name, runs in groups.items():
            held = np.array([r["held_out_success"] for r in runs])
            mean, std = _spread(held)
            spreads[name] = {"group": name, "seeds": len(runs), "held_out_mean": mean, "held_out_std": std}
            out.append(f"| {name} | {len(runs)} | {_pct(mean)} ± {100 * std:.0f} | "
                       f"{_pct(held.min())}–{_pct(held.max())} | "
                       f"{_pct(np.mean([r['mean_best_success'] for r in runs]))} |")
        several = [g for g in spreads.values() if g["seeds"] > 1 and g["group"] != "fixed"]
        if "fixed" in spreads and spreads["fixed"]["seeds"] > 1 and several:
            out.append("\nHeld-out success against `fixed`, with the standard error over seeds (under two standard "
                       "errors: inside the spread):\n")
            out += [_difference(g, spreads["fixed"]) for g in several]
        out.append("")
    ladder = load("ladder")
    if ladder:
        out.append(f"### Budget ladder: MT10 fixed goals ({budget})\n")
        out.append("| fitness | mean best success (training) | tasks solved | solved | generations | env steps | "
                   "evolution s |")
        out.append("|---|---|---|---|---|---|---|")
        for name, s in ladder["runs"].items():
            label = "median return (paper)" if name == "return" else "return + early-success bonus 10"
            solved = ", ".join(t.removesuffix("-v3") for t, v in zip(s["tasks"], s["best_success"]) if v > 0)
            out.append(f"| {label} | {_pct(s['mean_best_success'])} | {sum(v > 0 for v in s['best_success'])}/10 | "
                       f"{solved} | {s['generations']} | {s['env_steps']:,} | {s['wall_s']:.0f} |")
        out.append("")
    return "\n".join(out)


PAPER_MT10R_STEPS = 600 * 1001 * 300 * 200
"""The paper's MT-10-R budget: 600 individuals (P_k 60 x 10 tasks), 1001 evaluated generations, E 300 x S 200."""


PAPER_STATED_SAMPLES = 6e6
"""The processed samples the paper states below Table II (6 x 10^6; 15 x 10^6 for its RL baselines)."""


def budgets_markdown() -> str:
    """The budgets against the paper's: env steps of one MT10 run with fixed goals (P_k x K x (generations + 1) x
    S x E; a randomized-goal run of half the generations costs the same) and per evaluated individual."""
    out = ["| budget | P_k | generations | S | E | env steps per MT10 run | paper's MT-10-R ÷ this | "
           "env steps per evaluation | paper's (E 300 × S 200) ÷ this |", "|---|---|---|---|---|---|---|---|---|"]
    for name, b in BUDGETS.items():
        if name == "tiny":
            continue
        run = 10 * b.pop_per_task * (b.generations + 1) * b.steps * b.episodes
        per = b.steps * b.episodes
        out.append(f"| {name} | {b.pop_per_task} | {b.generations} | {b.steps} | {b.episodes} | {run:,} | "
                   f"{PAPER_MT10R_STEPS / run:,.0f} | {per:,} | {300 * 200 / per:,.0f} |")
    out.append(f"\nThe paper's budget, two ways: the text below Table II states {PAPER_STATED_SAMPLES:.0e} processed "
               f"samples; Table II's settings imply 600 × 1001 × 300 × 200 = {PAPER_MT10R_STEPS:.2e} env steps for an "
               "MT-10-R run. The authors' episodes end at the first success, so the second is an upper bound; the "
               "paper does not say how the first was counted. The ratios above use the second.\n")
    return "\n".join(out)


def commands_markdown(budget: str, docs: Path) -> str:
    """One row per experiment with committed results at ``budget``: its command, runs and evolution time."""
    out = ["| experiment | command | runs | evolution time here, all runs |", "|---|---|---|---|"]
    for name, experiment in EXPERIMENTS.items():
        path = docs / "results" / f"{name}_{budget}.json"
        if not path.exists():
            continue
        runs = json.loads(path.read_text())["runs"]
        wall = sum(s["wall_s"] for s in runs.values())
        out.append(f"| {name} | `python -m amfea_ros.experiments run {name} --budget {budget}` | "
                   f"{len(runs)} of {len(experiment.runs)}: {', '.join(runs)} | {wall / 60:.1f} min |")
    return "\n".join(out) + "\n"


def _inside_spread(a: dict, b: dict, key: str = "held_out") -> tuple[float, float]:
    """Difference of two groups' means and its standard error (sqrt(s_a^2/n_a + s_b^2/n_b))."""
    diff = a[f"{key}_mean"] - b[f"{key}_mean"]
    se = float(np.sqrt(a[f"{key}_std"] ** 2 / a["seeds"] + b[f"{key}_std"] ** 2 / b["seeds"]))
    return diff, se


def rq4r_markdown(rq4r: dict, budget: str, title: str | None = None, baseline: str = "adaptive") -> str:
    rows = [r for r in rq4r["table"] if "held_out_mean" in r]
    title = title or (f"RQ4 on randomized goals: held-out success of the variants ({budget}, MT-10-R, equal env "
                      "steps; paper's Table VI beside)")
    out = [f"### {title}\n",
           "| runs | variant | RMP update | seeds | held-out success mean ± std | min–max | "
           "training success mean ± std | env steps per run | paper, Table VI (MT-10-R) | authors' results file |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        same = r["group"] == r["variant"]
        paper = PAPER_TABLE_VI.get(r["variant"]) if same else None
        authors = AUTHORS_RESULTS_MT10R.get(r["variant"]) if same else None
        update = r["rmp_update"] if r["variant"] in ("adaptive", "improved") else "—"
        out.append(f"| {r['group']} | {r['variant']} | {update} | {r['seeds']} | {_pct(r['held_out_mean'])} ± "
                   f"{100 * r['held_out_std']:.0f} | {_pct(r['held_out_min'])}–{_pct(r['held_out_max'])} | "
                   f"{_pct(r['mean'])} ± {100 * r['std']:.0f} | {r['env_steps']:,} | "
                   f"{'—' if paper is None else f'{paper}%'} | {'—' if authors is None else f'{authors}%'} |")
    out.append("\nThe paper's Table VI and the authors' results file label the two fixed-rmp columns the other way "
               "round (no transfer 73.2 / full transfer 63.4 in the table, FULL0 63.4 / FULL1 73.2 in the file).")
    base = next((r for r in rows if r["group"] == baseline), None)
    if base:
        out.append(f"\nEach difference from `{baseline}` in held-out success, with its standard error over seeds "
                   "(a difference under two standard errors is inside the spread):\n")
        out += [_difference(r, base) for r in rows if r is not base]
    by = {r["group"]: r for r in rows}
    pairs = [(by[g], by[g.removesuffix("_reference")]) for g in by
             if g.endswith("_reference") and g.removesuffix("_reference") in by]
    if pairs:
        out.append("\nThe RMP update alone (the same variant under the authors' directional update against the "
                   "symmetric one):\n")
        out += [_difference(a, b, f"{a['group']} against {b['group']}") for a, b in pairs]
    out.append("")
    return "\n".join(out)


def _difference(r: dict, base: dict, label: str | None = None) -> str:
    """One line: a group's held-out success against a baseline group's, and whether it is inside the spread."""
    diff, se = _inside_spread(r, base)
    if min(r["seeds"], base["seeds"]) < 3:  # two seeds' standard deviation is no measure of the spread
        verdict = "too few seeds to compare against a spread"
    elif abs(diff) < 2 * se:
        verdict = "inside the spread"
    else:
        verdict = f"better than {base['group']}" if diff > 0 else f"worse than {base['group']}"
    return f"- {label or r['group']}: {100 * diff:+.1f} points (standard error {100 * se:.1f}): {verdict}."


def _initial_genes(config: dict) -> str:
    scale = config["algorithm"]["init_weight_scale"]
    return "uniform over the box" if scale == 0 else f"box centre ± {scale:g}"


def _config_of(payload: dict, group: str) -> dict:
    """The configuration of a group's first run (its runs differ only in the seed)."""
    return next(s["config"] for n, s in payload["runs"].items() if _group(n) == group)


LEVERS = {"default": "the defaults (`--preset reference`)",
          "bonus": "episodes end at the first success, +10 per step not run (`--early-success-bonus 10`)",
          "improved": "the improved variant (`--variant improved`)",
          "pop20": "P_k 20, 30 generations (equal env steps)",
          "pop5": "P_k 5, 120 generations (equal env steps)",
          "random": "randomized goals, a new goal per generation, survivors re-evaluated (30 generations: equal env "
                    "steps)",
          "mutation100": "per-gene mutation probability 0.001: about 93 of MT10's 93,188 genes per child instead of "
                         "one (1/D)",
          "random_keep": "randomized goals, a new goal per generation, survivors keep their fitness (the authors' "
                         "code; 60 generations)",
          "authors_bonus": "the authors' early-success bonus: episodes end at the first success, + 0.75 x the env's "
                           "target_reward per step left (drawer, window and door tasks; none elsewhere)",
          "obs_norm": "inputs centred and scaled by the ranges of random-walk rollouts on 10 goals per task "
                      "(`--obs-norm rollout`)"}
"""What each group of the levers experiment changes against the defaults."""


def levers_markdown(levers: dict, budget: str) -> str:
    """The levers experiment: held-out success of each lever against the defaults on the same seeds, by the
    project's spread rule. (No wall-clock column: these runs shared the machine with other work.)"""
    rows = [r for r in levers["table"] if "held_out_mean" in r]
    out = [f"### Sample-efficiency levers at the default demo budget (MT10, fixed goals; {budget})\n",
           "| lever | what it changes | seeds | held-out success mean ± std | min–max | training success mean ± std | "
           "env steps per run |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['group']} | {LEVERS.get(r['group'], '')} | {r['seeds']} | {_pct(r['held_out_mean'])} ± "
                   f"{100 * r['held_out_std']:.0f} | {_pct(r['held_out_min'])}–{_pct(r['held_out_max'])} | "
                   f"{_pct(r['mean'])} ± {100 * r['std']:.0f} | {r['env_steps']:,} |")
    if any(r["group"] == "default" for r in rows):
        out.append("\nHeld-out success against the defaults on the same seeds, with the standard error over seeds "
                   "(under two standard errors: inside the spread, not kept):\n")
        out += [_difference(r, _default_on_seeds_of(levers["runs"], r["group"]), f"{r['group']} (seeds "
                            f"{_seed_list(levers['runs'], r['group'])})") for r in rows if r["group"] != "default"]
    return "\n".join(out) + "\n"


def _seeds_of(runs: dict, group: str) -> list[int]:
    return sorted(int(n.rsplit("_s", 1)[1]) for n, s in runs.items() if _group(n) == group and s.get("complete", True))


def _seed_list(runs: dict, group: str) -> str:
    seeds = _seeds_of(runs, group)
    return f"{seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else ", ".join(map(str, seeds))


def _default_on_seeds_of(runs: dict, group: str) -> dict:
    """The levers' ``default`` row over the seeds that ``group`` ran."""
    seeds = set(_seeds_of(runs, group))
    same = {n: s for n, s in runs.items() if _group(n) == "default" and int(n.rsplit("_s", 1)[1]) in seeds}
    return rq4_table(same)[0]


def network_markdown(network: dict, rq4r: dict | None, budget: str) -> str:
    """The network experiment: the tanh network with the symmetric update against ``--preset reference``, and the
    preset against rq4r's ``adaptive_reference`` (same update and SBX, tanh network), which leaves the network
    and the initial genes as the only difference."""
    rows = [r for r in network["table"] if "held_out_mean" in r]
    out = [f"### Network and search: the tanh network against the authors' configuration (`--preset reference`), "
           f"randomized goals ({budget})\n",
           "| runs | network | initial genes | RMP update | SBX | seeds | held-out success mean ± std | min–max | "
           "training success mean ± std | env steps per run |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = _config_of(network, r["group"])
        out.append(f"| {r['group']} | {c['space']['activation']} | {_initial_genes(c)} | {r['rmp_update']} | "
                   f"{c['algorithm']['sbx_variant']} | {r['seeds']} | {_pct(r['held_out_mean'])} ± "
                   f"{100 * r['held_out_std']:.0f} | {_pct(r['held_out_min'])}–{_pct(r['held_out_max'])} | "
                   f"{_pct(r['mean'])} ± {100 * r['std']:.0f} | {r['env_steps']:,} |")
    by = {r["group"]: r for r in rows}
    out.append("\nHeld-out success, differences with their standard error over seeds (under two standard errors: "
               "inside the spread):\n")
    for a, b, what in (("reference", "tanh", "network, initial genes and RMP update"),
                       ("reference_centre", "tanh", "network and RMP update"),
                       ("reference_centre", "reference", "initial genes alone")):
        if a in by and b in by:
            out.append(_difference(by[a], by[b], f"{a} against {b} ({what})"))
    alone = next((r for r in (rq4r or {}).get("table", []) if r["group"] == "adaptive_reference"), None)
    if alone and "held_out_mean" in alone:
        genes = _initial_genes(_config_of(rq4r, "adaptive_reference"))
        for a, what in (("reference", "network and initial genes"), ("reference_centre", "network alone")):
            if a in by:
                out.append(_difference(by[a], alone, f"{a} against rq4r's adaptive_reference (tanh network, genes "
                                                     f"{genes}, the same RMP update and SBX: {what})"))
    same = [n for n, s in network["runs"].items() if _group(n) == "tanh" and rq4r and
            rq4r["runs"].get(n.replace("tanh", "adaptive"), {}).get("held_out_success") == s["held_out_success"]]
    if same:
        out.append(f"\nThe tanh runs repeat rq4r's adaptive runs (same settings and seeds): {len(same)} of "
                   f"{sum(_group(n) == 'tanh' for n in network['runs'])} give the same held-out success to the last "
                   "episode.")
    out.append("")
    return "\n".join(out)


def init_markdown(init: dict, budget: str) -> str:
    """The init experiment: per network and initial genes, how many seeds solved the task and the success rates."""
    out = [f"### Initial genes on one task: reach-v3, fixed goal, P_k 16, 20 generations ({budget})\n",
           "| runs | network | initial genes | seeds | seeds solved (training) | held-out success mean ± std | "
           "env steps per run |", "|---|---|---|---|---|---|---|"]
    for r in init["table"]:
        c = _config_of(init, r["group"])
        solved = sum(s["mean_best_success"] == 1.0 for n, s in init["runs"].items() if _group(n) == r["group"])
        held = f"{_pct(r['held_out_mean'])} ± {100 * r['held_out_std']:.0f}" if "held_out_mean" in r else "—"
        out.append(f"| {r['group']} | {c['space']['activation']} | {_initial_genes(c)} | {r['seeds']} | "
                   f"{solved} of {r['seeds']} | {held} | {r['env_steps']:,} |")
    out.append("")
    return "\n".join(out)


def _seed_stats(values: np.ndarray) -> dict:
    """A per-seed quantity as ``_inside_spread`` reads a group (key ``d``)."""
    mean, std = _spread(values)
    return {"d_mean": mean, "d_std": std, "seeds": values.size}


def rq1r_markdown(rq1r: dict, budget: str) -> str:
    sep, runs = rq1r["twin_separation"], rq1r["runs"]
    out = [f"### RQ1 on randomized goals: do twins find each other? ({budget})\n",
           "| run | RMP update | final RMP, twin pairs | final RMP, other pairs | improving crossovers, twin pairs | "
           "improving crossovers, other pairs | held-out success | training success |",
           "|---|---|---|---|---|---|---|---|"]
    for name, t in sep.items():
        s = runs[name]
        out.append(f"| {name} | {s['config']['algorithm'].get('rmp_update', 'symmetric')} | {t['rmp_twin_mean']:.3f} | "
                   f"{t['rmp_other_mean']:.3f} | {100 * t['improving_rate_twin']:.1f}% of {t['crossovers_twin']:,} | "
                   f"{100 * t['improving_rate_other']:.1f}% of {t['crossovers_other']:,} | "
                   f"{_pct(s['held_out_success'])} | {_pct(s['mean_best_success'])} |")
    groups = _by_group(sep)
    out.append("\nOver seeds, twin pairs minus the other pairs (mean ± std; t = mean / standard error; seeds where "
               "the twin pairs are ahead):\n")
    separations = {}
    for name, ts in groups.items():
        rmp = np.array([t["rmp_twin_mean"] - t["rmp_other_mean"] for t in ts])
        rate = np.array([t["improving_rate_twin"] - t["improving_rate_other"] for t in ts])
        separations[name] = (rmp, rate)
        parts = []
        for label, d, scale, digits, unit in (("final RMP", rmp, 1, 3, ""),
                                              ("improving share", rate, 100, 1, " points")):
            mean, std = _spread(d)
            t_value = mean / (std / np.sqrt(d.size)) if d.size > 1 and std > 0 else float("nan")
            parts.append(f"{label} {scale * mean:+.{digits}f} ± {scale * std:.{digits}f}{unit} (t = {t_value:.1f}; "
                         f"ahead in {int((d > 0).sum())} of {d.size})")
        out.append(f"- {name} ({len(ts)} seeds): " + "; ".join(parts) + ".")
    if len(separations) == 2:
        (a, (ra, sa)), (b, (rb, sb)) = separations.items()
        out.append(f"\n{b} against {a}, the separation itself (difference of means, standard error over seeds):\n")
        for label, x, y, scale, digits, unit in (("final RMP", rb, ra, 1, 3, ""),
                                                 ("improving share", sb, sa, 100, 1, " points")):
            diff, se = _inside_spread(_seed_stats(x), _seed_stats(y), key="d")
            verdict = "inside the spread" if abs(diff) < 2 * se else ("larger" if diff > 0 else "smaller")
            out.append(f"- {label}: {scale * diff:+.{digits}f}{unit} (standard error {scale * se:.{digits}f}): "
                       f"{verdict}.")
    out.append("")
    return "\n".join(out)


BLOCK = re.compile(r"(<!-- tables:(?P<budget>\w+)(?::(?P<only>[\w,]+))? -->\n)(.*?)(<!-- /tables -->)", re.S)
"""A generated block of docs/results.md: ``<!-- tables:<budget>[:<experiment>,...] -->`` ... ``<!-- /tables -->``."""


def regenerate(text: str, docs: Path) -> str:
    """``text`` with every generated block replaced by the tables of its budget (and experiments) from the
    committed summaries: what ``tables --write`` writes and tests/test_experiments.py checks."""
    def block(m: re.Match) -> str:
        only = tuple(m.group("only").split(",")) if m.group("only") else None
        return f"{m.group(1)}\n{markdown_tables(m.group('budget'), docs, only)}\n{m.group(5)}"

    return BLOCK.sub(block, text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list")
    t = sub.add_parser("tables", help="print the markdown tables of docs/results.md for one budget, or with --write "
                                      "regenerate every generated block of docs/results.md")
    t.add_argument("--budget", default="smoke", choices=sorted(BUDGETS))
    t.add_argument("--docs", default="docs")
    t.add_argument("--write", action="store_true", help="rewrite the generated blocks of <docs>/results.md")
    for command in ("run", "report"):
        c = sub.add_parser(command)
        c.add_argument("experiment", choices=sorted(EXPERIMENTS))
        c.add_argument("--budget", default="smoke", choices=sorted(BUDGETS))
        c.add_argument("--root", default="runs/experiments")
        c.add_argument("--docs", default="docs")
        add_arguments(c, (), ("workers",), presets=False)
        c.add_argument("--only", nargs="*", help="run only these runs of the experiment")
    a = p.parse_args(argv)
    if a.command == "list":
        for e in EXPERIMENTS.values():
            print(f"{e.name}: {e.question}; runs: {', '.join(r.name for r in e.runs)}")
        for n, b in BUDGETS.items():
            print(f"budget {n}: {vars(b)}")
        return 0
    if a.command == "tables":
        if a.write:
            path = Path(a.docs) / "results.md"
            path.write_text(regenerate(path.read_text(), Path(a.docs)))
            print(path)
        else:
            print(markdown_tables(a.budget, Path(a.docs)))
        return 0
    if a.command == "run":
        code = execute(a.experiment, a.budget, Path(a.root), a.workers, a.only)
        if code:
            return code
    payload = report(a.experiment, a.budget, Path(a.root), Path(a.docs))
    print(json.dumps({n: round(s["mean_best_success"], 3) for n, s in payload["runs"].items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
