"""i) Env construction: a task's scene compiled again for every env against a copy of the one compiled per process, and
a custom task list's held-out env with its 50 goals drawn by Metaworld against the goals kept from an earlier draw.

Evaluators build envs again and again: the training env of each task, the normaliser's, and a held-out env at every
held-out evaluation (each starts from Metaworld's seeded state, so every evaluation judges on the same goals). What is
timed, per task and median over repeats, sides alternating within each repeat:

- ``stock``: ``make_env(task, fast=False)``, Metaworld's own class (the XML compiled each time);
- ``fast``: ``make_env(task)`` once the process has compiled the task's scene (a copy of that model);
- ``held-out, drawn``: ``held_out_env("custom", task, 1)`` as it was built before the goal sets were kept:
  ``metaworld.MT1(task, seed)`` drawing its 50 goals (a reset each) and the stock class compiling the scene;
- ``held-out, kept``: ``held_out_env("custom", task, 1)`` in a process that has not built it yet (its memo
  cleared), the goals read from the kept file.

    python -m benchmarks.env_build --json docs/results/bench_env_build.json     # MT10, 5 repeats
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from amfea_ros.core import resolve_tasks
from amfea_ros.settings import add_setting_flags

from .common import machine, median, table, write_json


def drawn_held_out_env(task: str, seed: int):
    """The held-out env built the way it was before the goal sets were kept: Metaworld's own draw and class."""
    import gymnasium as gym
    import metaworld

    bench = metaworld.MT1(task, seed=seed)
    env = metaworld._init_each_env(env_cls=bench.train_classes[task], tasks=list(bench.train_tasks), seed=seed,
                                   num_tasks=1, env_id=0)
    return gym.vector.SyncVectorEnv([lambda: env], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_setting_flags(p, {"tasks": "MT10"})
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    args = p.parse_args(argv)
    os.environ["AMFEA_CACHE_DIR"] = tempfile.mkdtemp(prefix="env_build-")  # a cache of this run's own
    from amfea_ros.envs import metaworld_env
    from amfea_ros.envs.held_out import held_out_env

    seed = 1

    def kept(task: str):
        metaworld_env._BENCHMARKS.clear()  # a process that has not built it yet: the goals come from the file
        return held_out_env("custom", task, seed)

    sides = {
        "stock": lambda task: metaworld_env.make_env(task, fast=False),
        "fast": lambda task: metaworld_env.make_env(task),
        "held_out_drawn": lambda task: drawn_held_out_env(task, seed),
        "held_out_kept": kept,
    }
    rows = []
    for task in resolve_tasks(args.tasks):
        for build in sides.values():  # warm-up: the process's compiled scene, the kept goals, lazy imports
            build(task).close()
        times: dict[str, list[float]] = {name: [] for name in sides}
        for _ in range(args.repeats):
            for name, build in sides.items():
                start = time.perf_counter()
                env = build(task)
                times[name].append((time.perf_counter() - start) * 1e3)
                env.close()
        ms = {name: median(values) for name, values in times.items()}
        rows.append({"task": task, **{f"{name}_ms": value for name, value in ms.items()},
                     "env_speedup": ms["stock"] / ms["fast"],
                     "held_out_speedup": ms["held_out_drawn"] / ms["held_out_kept"]})
        print(f"{task:30s} stock {ms['stock']:.1f}  fast {ms['fast']:.1f} ms  x{rows[-1]['env_speedup']:.1f}   "
              f"held-out drawn {ms['held_out_drawn']:.0f}  kept {ms['held_out_kept']:.1f} ms  "
              f"x{rows[-1]['held_out_speedup']:.1f}", flush=True)
    keys = ["stock_ms", "fast_ms", "env_speedup", "held_out_drawn_ms", "held_out_kept_ms", "held_out_speedup"]
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys if k.endswith("_ms")}
    mean["env_speedup"] = mean["stock_ms"] / mean["fast_ms"]
    mean["held_out_speedup"] = mean["held_out_drawn_ms"] / mean["held_out_kept_ms"]
    print()
    print(f"machine: {machine()}")
    print(f"median of {args.repeats} repeats, sides alternating")
    print(table(["task", "stock ms", "fast ms", "speed-up", "held-out drawn ms", "held-out kept ms", "speed-up"],
                [[r["task"], *(r[k] for k in keys)] for r in rows]))
    print(f"\n{args.tasks} mean: env {mean['env_speedup']:.1f}x, held-out env {mean['held_out_speedup']:.1f}x")
    write_json(args.json, {"suite": args.tasks, "repeats": args.repeats, "rows": rows, "mean": mean})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
