"""Judge a run's policies again by Metaworld's own evaluation: the same code as a run's held-out evaluation.

    python -m amfea_ros.evaluate runs/latest                # its own seed and episodes: its summary's numbers
    python -m amfea_ros.evaluate runs/latest/best/00_reach-v3.npz --episodes 20 --seed 3
    python -m amfea_ros.evaluate runs/latest --json               # one JSON line
    python -m amfea_ros.evaluate runs/latest --plot judged.png    # per-task success, and the hand's path to its goal
    python -m amfea_ros.evaluate runs/latest --stock              # on Metaworld's own task classes (same numbers)
    python -m amfea_ros.evaluate runs/latest --video videos/      # a video per task of held-out episodes

A run folder (or its ``best/``) is judged as its run judged it: each task as env k of Metaworld's vector env of the
run's task list (``Meta-World/MT10``, ``MT50`` or ``custom-mt-envs``), seeded with the run's ``held_out_seed``,
``held_out_episodes`` per task (both overridable); one ``.npz`` alone is judged as a one-task custom list.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .envs import EvalSettings, EvaluatorPool
from .envs.held_out import held_out_env, summarize
from .orchestration.policyfile import PolicyFileError, Served, load_policies


def judge(served: Served, *, seed: int, episodes: int, workers: int = -1, progress=None, fast: bool = True) -> dict:
    """Metaworld's evaluation of every served policy, in parallel: the summary's held-out fields, per task in the
    order of the policies."""
    results = {}
    with EvaluatorPool(EvalSettings(), workers) as pool:
        for key, result in pool.imap(served.held_out_jobs(seed, episodes, fast)):
            results[key] = result
            if progress is not None:
                progress(len(results), len(served.policies), served.tasks[key], result)
    ordered = {i: results[p.index] for i, p in enumerate(served.policies)}
    out = summarize([p.task for p in served.policies], ordered)
    out["tasks"] = [p.task for p in served.policies]
    out["held_out_seed"] = seed
    return out


def hand_paths(served: Served, seed: int, per_task: int = 3) -> dict[str, list[dict]]:
    """For ``per_task`` held-out episodes of each task: the hand's path and the goal (from the observation:
    hand xyz at 0:3, goal xyz at 36:39), and whether it succeeded."""
    paths: dict[str, list[dict]] = {}
    for p in served.policies:
        job = served.held_out_jobs(seed, per_task)[served.policies.index(p)]
        policy = p.policy()
        envs = held_out_env(job.protocol, job.task, job.seed)
        episodes = []
        try:
            obs, _ = envs.reset()
            hand, success = [obs[0, :3].copy()], False
            goal = obs[0, 36:39].copy()
            while len(episodes) < per_task:
                obs, _, terminated, truncated, info = envs.step(np.asarray(policy(obs[0]))[None])
                success = success or bool(np.asarray(info.get("success", [0]))[0])
                if terminated[0] or truncated[0]:
                    episodes.append({"hand": np.array(hand), "goal": goal, "success": success})
                    hand, success = [obs[0, :3].copy()], False
                    goal = obs[0, 36:39].copy()
                else:
                    hand.append(obs[0, :3].copy())
        finally:
            envs.close()
        paths[f"{p.index:02d} {p.task}"] = episodes
    return paths


def plot(result: dict, paths: dict[str, list[dict]], out: Path) -> Path:
    """Per-task held-out success, and each task's hand paths against their goals (top: x-y, side: x-z)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(paths)
    fig = plt.figure(figsize=(4 + 2.2 * k, 7))
    grid = fig.add_gridspec(3, max(k, 1), height_ratios=[1.2, 1, 1])
    ax = fig.add_subplot(grid[0, :])
    ax.bar(range(len(result["tasks"])), result["held_out_success_per_task"], color="tab:blue")
    ax.set_xticks(range(len(result["tasks"])), result["tasks"], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel("held-out success")
    ax.set_title(f"held-out success {result['held_out_success']:.2f} ({result['held_out_episodes']} episodes per "
                 f"task, Metaworld's evaluation, seed {result['held_out_seed']})")
    for col, (name, episodes) in enumerate(paths.items()):
        for row, (a, b, label) in enumerate(((0, 1, "y"), (0, 2, "z")), start=1):
            axp = fig.add_subplot(grid[row, col])
            for e in episodes:
                colour = "tab:green" if e["success"] else "tab:red"
                axp.plot(e["hand"][:, a], e["hand"][:, b], color=colour, lw=1)
                axp.plot(e["hand"][0, a], e["hand"][0, b], "o", color=colour, ms=3)
                axp.plot(e["goal"][a], e["goal"][b], "*", color="black", ms=9)
            axp.set_xlabel("x (m)", fontsize=7)
            axp.set_ylabel(f"{label} (m)", fontsize=7)
            axp.tick_params(labelsize=6)
            if row == 1:
                axp.set_title(f"{name}\n(top view; side below)", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("path", help="a run folder, its best/ folder, or one best-policy .npz")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per task (default: the run's "
                        "held_out_episodes, 50 without a run)")
    parser.add_argument("--seed", type=int, default=None, help="Metaworld's held-out seed (default: the run's "
                        "held_out_seed, 1 without a run)")
    parser.add_argument("--workers", type=int, default=-1, help="processes (-1: one per core)")
    parser.add_argument("--json", action="store_true", help="print one JSON line instead of the table")
    parser.add_argument("--stock", action="store_true", help="step Metaworld's own task classes instead of the fast "
                        "path (the same numbers, slower)")
    parser.add_argument("--plot", metavar="FILE.png", help="draw per-task success and hand paths into this file")
    video = parser.add_argument_group("videos (amfea_ros.video): instead of the evaluation, film --episodes "
                                      "held-out episodes per task (default 1)")
    video.add_argument("--video", metavar="DIR", help="write the videos into this folder")
    video.add_argument("--task", action="append", help="only this task (repeatable)")
    video.add_argument("--format", choices=("mp4", "gif"), default="mp4")
    video.add_argument("--fps", type=int, default=30)
    video.add_argument("--size", default="320x240", type=_size, help="width x height in pixels (WIDTHxHEIGHT)")
    video.add_argument("--every", type=int, default=2, help="film every n-th step")
    video.add_argument("--camera", default="corner", help="Metaworld's camera (corner, topview, behindGripper, ...)")
    video.add_argument("--max-steps", type=int, default=None, help="cut each episode after this many steps")
    a = parser.parse_args(argv)
    try:
        served = load_policies(a.path)
    except PolicyFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    run_seed, run_episodes = served.held_out_defaults()
    seed = run_seed if a.seed is None else a.seed
    if a.video:
        return film_videos(served, a, seed)
    episodes = run_episodes if a.episodes is None else a.episodes
    if seed < 1 or episodes < 1:
        print(f"error: --seed must be >= 1 and --episodes >= 1, got {seed} and {episodes}", file=sys.stderr)
        return 2
    started = time.perf_counter()

    def progress(done: int, total: int, task: str, r) -> None:
        if not a.json:
            print(f"[{time.perf_counter() - started:6.1f}s] {done}/{total} {task}: success {r.success:.2f}",
                  flush=True)

    result = judge(served, seed=seed, episodes=episodes, workers=a.workers, progress=progress, fast=not a.stock)
    result["path"] = str(a.path)
    if a.plot:
        result["plot"] = str(plot(result, hand_paths(served, seed), Path(a.plot)))
    if a.json:
        print(json.dumps(result))
        return 0
    print(f"\nMetaworld's evaluation, {episodes} episodes per task, seed {seed}:")
    for task, success in zip(result["tasks"], result["held_out_success_per_task"]):
        print(f"  {task:32s} {success:.2f}")
    print(f"  held-out success {result['held_out_success']:.3f}" + (f"; plot {result['plot']}" if a.plot else ""))
    return 0


def _size(text: str) -> tuple[int, int]:
    """``--size``: ``WIDTHxHEIGHT`` in pixels, both positive."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() and int(p) > 0 for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT in pixels, such as 320x240")
    return int(parts[0]), int(parts[1])


def film_videos(served: Served, a: argparse.Namespace, seed: int) -> int:
    """``--video``: the videos, one line each; exit 2 with one line saying what is missing or wrong."""
    from .video import VideoError, VideoSettings, film

    try:
        width, height = a.size
        settings = VideoSettings(fps=a.fps, width=width, height=height, every=a.every, camera=a.camera,
                                 format=a.format)
        episodes = 1 if a.episodes is None else a.episodes
        if episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {episodes}")
        videos = film(served, a.video, seed=seed, episodes=episodes, tasks=a.task, settings=settings,
                      max_steps=a.max_steps,
                      progress=lambda v: print(f"{v['path']}  ({v['steps']} steps, "
                                               f"{'success' if v['success'] else 'no success'})", flush=True))
    except (VideoError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(videos))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
