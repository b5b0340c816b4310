"""c) Evolver time (operators, selection, RMP update) against evaluation time per generation, MT10 and MT50.

train_time is measured: the engine runs a few generations at Table II's population (P_k = 60) with synthetic
fitness, and each generation's ``ask`` (pairing, SBX, mutation) + ``tell`` (C+/C- counts, selection, eq. 5) is
timed, as the runner's train_time is. eval_time at a given budget is built from measured step times: every
task's fast env runs episodes of a random Table I MLP (reset included), and a generation costs
sum_k P_k * E * S * t_step(k) / cores. Two budgets are printed: the default one here (E = 1, S = 150) and the
paper's (E = 300 episodes of S = 200 steps, Table II/VII), with the paper's Table VII beside (train 4.2 s /
eval 216.9 s for MT10 = 1.9 %, 19.5 / 1036.3 s for MT50).

    python -m benchmarks.evolver_overhead --json docs/results/bench_evolver_overhead.json   # MT10, MT50
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from amfea_ros.core import AMFEA, AMFEAConfig, UnifiedSpace, architecture, resolve_tasks
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.envs.rollout import run_episode
from amfea_ros.policy.mlp import MLPPolicy
from amfea_ros.settings import add_setting_flags

from .common import machine, median, table, timed, write_json

PAPER = {"MT10": (4.2, 216.9), "MT50": (19.5, 1036.3)}
BUDGETS = {"default (E=1, S=150)": (1, 150), "paper (E=300, S=200)": (300, 200)}


def train_times(tasks: list[str], pop_per_task: int, generations: int) -> list[float]:
    space = UnifiedSpace([architecture(t) for t in tasks])
    engine = AMFEA(space, AMFEAConfig(pop_per_task=pop_per_task, generations=generations + 1), seed=0,
                   task_names=tasks)
    rng = np.random.default_rng(0)
    times = []
    while not engine.done:
        # one generation's evolver work: ask (offspring: pairing, SBX, mutation) + tell (C+/C-, selection, eq. 5)
        start = time.perf_counter()
        requests = engine.ask()
        ask_done = time.perf_counter()
        fitness = rng.random(len(requests)).tolist()  # stands in for evaluation, not timed
        tell_start = time.perf_counter()
        engine.tell([r.individual_id for r in requests], fitness)
        if engine.generation > 1:  # generation 0 is the initial population
            times.append((ask_done - start) + (time.perf_counter() - tell_start))
    return times


def step_times(tasks: list[str], steps: int, episodes: int) -> dict[str, float]:
    evaluator = TaskEvaluator(EvalSettings(steps=steps), fast=True)
    out = {}
    for task in tasks:
        space = UnifiedSpace([architecture(task)])
        policy = MLPPolicy(architecture(task), space.decode_flat(np.random.default_rng(1).uniform(0.3, 0.7,
                                                                                              space.dim), 0))
        env = evaluator.env(task)
        run_episode(env, policy, steps)
        out[task] = timed(lambda env=env, p=policy: [run_episode(env, p, steps) for _ in range(episodes)]) / (
            episodes * steps)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suites", default="MT10,MT50")
    add_setting_flags(p, {"pop_per_task": 60, "generations": 4})
    p.add_argument("--cores", type=int, default=os.cpu_count() or 1, help="evaluation cores assumed")
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    args = p.parse_args(argv)
    rows, step_ms = [], {}
    for suite in args.suites.split(","):
        tasks = resolve_tasks(suite)
        times = train_times(tasks, args.pop_per_task, args.generations)
        train = median(times)
        per_step = step_times(tasks, 150, 2)
        step_ms[suite] = float(np.mean(list(per_step.values())) * 1e3)
        print(f"{suite}: train_time per generation {', '.join(f'{t:.2f}' for t in times)} s; "
              f"mean env step {step_ms[suite]:.3f} ms", flush=True)
        for label, (episodes, steps) in BUDGETS.items():
            evaluation = sum(args.pop_per_task * episodes * steps * t for t in per_step.values()) / args.cores
            rows.append((suite, len(tasks) * args.pop_per_task, label, train, evaluation, 100 * train / evaluation))
        paper_train, paper_eval = PAPER.get(suite, (float("nan"), float("nan")))
        rows.append((suite, len(tasks) * args.pop_per_task, "paper's Table VII (56 cores)", paper_train, paper_eval,
                     100 * paper_train / paper_eval))
    print()
    print(f"machine: {machine()}; eval_time assumes {args.cores} evaluation cores; "
          f"train_time median of {args.generations} generations")
    print(table(["suite", "population", "budget", "train_time s", "eval_time s", "train/eval %"], rows))
    print("\ntarget: train/eval <= 1 %")
    keys = ("suite", "population", "budget", "train_s", "eval_s", "train_eval_pct")
    write_json(args.json, {"pop_per_task": args.pop_per_task, "generations": args.generations, "cores": args.cores,
                           "mean_step_ms": step_ms, "rows": [dict(zip(keys, row)) for row in rows]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
