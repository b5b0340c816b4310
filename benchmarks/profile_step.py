"""Where an env step goes: cProfile of stock and fast Metaworld envs over the same episodes, top functions by own time.

    python -m benchmarks.profile_step                  # MT10, stock then fast
    python -m benchmarks.profile_step --tasks push-v3,reach-v3 --top 15
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import numpy as np

from amfea_ros.core import resolve_tasks
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.settings import add_setting_flags


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_setting_flags(p, {"tasks": "MT10", "steps": 150, "episodes": 3})
    p.add_argument("--top", type=int, default=20)
    a = p.parse_args(argv)
    tasks = resolve_tasks(a.tasks)
    actions = np.random.default_rng(0).uniform(-1, 1, (a.steps, 4))
    for fast in (False, True):
        evaluator = TaskEvaluator(EvalSettings(steps=a.steps), fast=fast)
        envs = [evaluator.env(t) for t in tasks]
        for env in envs:  # first reset outside the profile
            env.reset()

        def run(envs=envs):
            for env in envs:
                for _ in range(a.episodes):
                    env.reset()
                    for action in actions:
                        env.step(action)

        profile = cProfile.Profile()
        profile.runcall(run)
        stats = pstats.Stats(profile)
        total = stats.total_tt
        steps = len(tasks) * a.episodes * a.steps
        print(f"\n=== {'fast' if fast else 'stock'}: {total / steps * 1e3:.3f} ms per step under the profiler "
              f"({steps} steps, resets included)")
        stats.sort_stats("tottime").print_stats(a.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
