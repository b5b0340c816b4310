"""a) Env step time, fast path vs stock Metaworld, per task and MT10 / MT50 means.

What is timed is the env side of what an evaluator does: episodes of S steps on one env, each starting with
``reset()`` under the run's fixed goal. The actions are those a policy MLP (Table I architecture, random weights)
chose in a first episode, replayed open-loop: the scene is deterministic, so both envs go through the same states,
and the policy's own cost (~10 µs a step) stays out of the ratio. Fast and stock alternate within every repeat, so
both see the same machine load; each cell is the median over repeats, in milliseconds per env step (reset included,
amortised over S). The MuJoCo floor (``mj_step`` with the env's frame skip plus one ``mj_forward``,
which stock performs each step) is printed beside them.

    python -m benchmarks.env_step --json docs/results/bench_env_step_mt10.json                 # 5 repeats
    python -m benchmarks.env_step --tasks MT50 --repeats 3 --json docs/results/bench_env_step_mt50.json
"""

from __future__ import annotations

import argparse

import numpy as np

from amfea_ros.core import UnifiedSpace, architecture, resolve_tasks
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.policy.mlp import MLPPolicy
from amfea_ros.settings import add_setting_flags

from .common import machine, median, table, timed, write_json


def record_actions(env, policy, steps: int) -> list[np.ndarray]:
    obs, _ = env.reset()
    actions = []
    for _ in range(steps):
        actions.append(policy(obs))
        obs, *_ = env.step(actions[-1])
    return actions


def replay(env, actions) -> None:
    env.reset()
    for action in actions:
        env.step(action)


def physics_floor(env, steps: int) -> float:
    import mujoco

    model, data = env.model, env.data
    env.reset()

    def loop():
        for _ in range(steps):
            mujoco.mj_step(model, data, nstep=env.frame_skip)
            mujoco.mj_forward(model, data)

    return timed(loop) / steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_setting_flags(p, {"tasks": "MT10", "steps": 150, "episodes": 4})
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    args = p.parse_args(argv)
    tasks = resolve_tasks(args.tasks)
    settings = EvalSettings(steps=args.steps)
    evaluators = {"stock": TaskEvaluator(settings, fast=False), "fast": TaskEvaluator(settings, fast=True)}
    rows, stock_means, fast_means = [], [], []
    for task in tasks:
        space = UnifiedSpace([architecture(task)])
        genes = np.random.default_rng(0).uniform(0.3, 0.7, space.dim)
        policy = MLPPolicy(architecture(task), space.decode_flat(genes, 0))
        envs = {name: ev.env(task) for name, ev in evaluators.items()}
        actions = record_actions(envs["fast"], policy, args.steps)
        for env in envs.values():  # warm-up: first (real) reset, caches, lazy imports
            replay(env, actions)
        times = {name: [] for name in envs}
        for _ in range(args.repeats):
            for name, env in envs.items():
                seconds = timed(lambda env=env, a=actions: [replay(env, a) for _ in range(args.episodes)])
                times[name].append(seconds / (args.episodes * args.steps) * 1e3)
        floor = physics_floor(evaluators["stock"].env(task), args.steps) * 1e3
        stock, fast = median(times["stock"]), median(times["fast"])
        stock_means.append(stock)
        fast_means.append(fast)
        rows.append((task, stock, fast, stock / fast, floor))
        print(f"{task:30s} stock {stock:.3f}  fast {fast:.3f} ms/step  x{stock / fast:.2f}  floor {floor:.3f}",
              flush=True)
    mean_stock, mean_fast = float(np.mean(stock_means)), float(np.mean(fast_means))
    rows.append((f"**{args.tasks} mean**", mean_stock, mean_fast, mean_stock / mean_fast,
                 float(np.mean([r[4] for r in rows]))))
    print()
    print(f"machine: {machine()}")
    print(f"S={args.steps}, {args.episodes} episodes per timing, median of {args.repeats} repeats, "
          "actions replayed (policy excluded)")
    print(table(["task", "stock ms/step", "fast ms/step", "speed-up", "MuJoCo floor ms/step"], rows))
    print(f"\n{args.tasks} mean speed-up (ratio of mean step times): {mean_stock / mean_fast:.2f}x (target >= 3x)")
    keys = ("task", "stock_ms", "fast_ms", "speedup", "floor_ms")
    write_json(args.json, {"suite": args.tasks, "steps": args.steps, "episodes": args.episodes,
                           "repeats": args.repeats, "rows": [dict(zip(keys, row)) for row in rows[:-1]],
                           "mean": dict(zip(keys[1:], rows[-1][1:]))})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
