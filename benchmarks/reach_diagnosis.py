"""Why reach-v3 stops short: the deployed reach policy of each committed laptop run, episode by episode on
Metaworld's held-out goals (MT10, the run's held-out seed, 500-step episodes ending at success, as
``python -m amfea_ros.evaluate`` judges it), and what the training fitness paid for the way each failure ended.

Per run it records: the held-out success (it must equal the run's summary: the same episodes), the success within
200 steps (the training episodes' length), of the failed episodes the closest the hand came to the goal, the
per-step reward Metaworld pays there (10 at the goal) and where the hand ended; and, where the folder keeps its
checkpoint, the held-out success of the search's own mean for reach at the end (against the deployed member). A
diagnostic: nothing here enters a run.

    python -m benchmarks.reach_diagnosis --json docs/results/reach_diagnosis_laptop.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from amfea_ros.envs.held_out import env_seed, held_out_env
from amfea_ros.orchestration.policyfile import load_policies
from amfea_ros.policy import make_policy

from .common import ROOT, write_json

TASK = "reach-v3"
SUCCESS_RADIUS = 0.05
"""reach-v3's success: the hand within 5 cm of the goal."""
TRAINING_STEPS = 200


def episodes(policy, tasks: list[str], seed: int, count: int) -> list[dict]:
    """``count`` held-out episodes of ``policy`` on reach, in Metaworld's order of goals."""
    index = tasks.index(TASK)
    env = held_out_env("MT10" if len(tasks) == 10 else "custom", TASK, env_seed(tasks, index, seed)).envs[0]
    out = []
    for _ in range(count):
        obs, _ = env.reset()
        distances, rewards, success_step = [], [], None
        for t in range(env.unwrapped.max_path_length):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            distances.append(float(np.linalg.norm(obs[:3] - obs[-3:])))
            rewards.append(float(reward))
            if info["success"]:
                success_step = t
                break
            if terminated or truncated:
                break
        closest = int(np.argmin(distances))
        out.append({"success_step": success_step, "closest": distances[closest], "closest_step": closest,
                    "closest_reward": rewards[closest], "end": distances[-1], "end_reward": rewards[-1],
                    "steps": len(distances)})
    env.close()
    return out


def centre_success(run: Path, tasks: list[str], seed: int, count: int) -> float | None:
    """Held-out success of reach's search mean at the end (an evolution strategy's centre), where the folder keeps
    its checkpoint: is it the choice of the deployed member that falls short, or the search itself?"""
    if not (run / "checkpoint.npz").exists():
        return None
    from amfea_ros.core import load_engine

    engine = load_engine(run / "checkpoint")
    if not hasattr(engine, "means"):
        return None
    k = tasks.index(TASK)
    activation = json.loads((run / "config.json").read_text())["space"]["activation"]
    policy = make_policy(engine.space.architectures[k], engine.space.decode_flat(engine.means[k], k), activation)
    eps = episodes(policy, tasks, seed, count)
    return float(np.mean([e["success_step"] is not None for e in eps]))


def diagnose(run: Path) -> dict:
    served = load_policies(run)
    seed, count = served.held_out_defaults()
    policy = next(p for p in served.policies if p.task == TASK).policy()
    eps = episodes(policy, served.tasks, seed, count)
    failed = [e for e in eps if e["success_step"] is None]
    summary = json.loads((run / "summary.json").read_text())
    evaluation = json.loads((run / "config.json").read_text())["evaluation"]
    return {
        "run": run.name, "fitness": evaluation.get("fitness", "return"), "training_episode_steps": evaluation["steps"],
        "episodes": len(eps),
        "success": float(np.mean([e["success_step"] is not None for e in eps])),
        "summary_success": summary["held_out_success_per_task"][served.tasks.index(TASK)],
        "success_within_training_steps": float(np.mean([e["success_step"] is not None
                                                        and e["success_step"] < TRAINING_STEPS for e in eps])),
        "failed": len(failed),
        "failed_closest_median": float(np.median([e["closest"] for e in failed])) if failed else None,
        "failed_within_twice_the_radius": float(np.mean([e["closest"] < 2 * SUCCESS_RADIUS for e in failed]))
        if failed else None,
        "failed_closest_reward_median": float(np.median([e["closest_reward"] for e in failed])) if failed else None,
        "failed_end_median": float(np.median([e["end"] for e in failed])) if failed else None,
        "failed_end_reward_median": float(np.median([e["end_reward"] for e in failed])) if failed else None,
        "centre_success": centre_success(run, served.tasks, seed, count),
        "success_reward": 10.0,
        "episodes_detail": eps,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", nargs="*", type=Path, help="run folders (default: every committed laptop run of the "
                   "evolution-strategy search)")
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    runs = a.runs or sorted(d for d in (ROOT / "docs/results/generalization_laptop").iterdir()
                            if d.name.startswith(("ars_solved_wide_s", "ars_progress_s")) and (d / "best").is_dir())
    rows = []
    for run in runs:
        row = diagnose(run)
        rows.append(row)
        print(f"{row['run']:>24}  fitness {row['fitness']:<8}  held-out {row['success']:.2f} (summary "
              f"{row['summary_success']:.2f})  within 200 steps {row['success_within_training_steps']:.2f}  failed "
              f"{row['failed']}: closest {row['failed_closest_median']}, end {row['failed_end_median']}, end reward "
              f"{row['failed_end_reward_median']}")
    if a.json:
        write_json(a.json, {"task": TASK, "success_radius": SUCCESS_RADIUS, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
