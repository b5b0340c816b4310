"""A served run drives the arm as well as Metaworld says it should: success over RunEpisode actions from an outside
node (goals drawn as Metaworld draws them, 500-step episodes ending at success) against Metaworld's own evaluation of
the same policy, side by side, with a two-proportion z.

    python -m benchmarks.served_success RUN_DIR --task reach-v3 --episodes 40 \
        --json docs/results/bench_served_success.json

The policy is the run's best of ``--task``; the action episodes run through ``bringup.py --serve RUN_DIR --arm TASK``
(policy server and arm as their own processes, on a private domain); Metaworld's evaluation is
``python -m amfea_ros.evaluate`` with the same number of episodes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.orchestration.processes import Children, ros_environment
from amfea_ros.runlog import RunPaths
from amfea_ros.transport.names import find_task

from .common import ROOT, write_json


def action_episodes(run: str, task: str, episodes: int, domain: int, timeout_s: float) -> list[dict]:
    """``episodes`` RunEpisode goals with an empty frame (drawn), each to its result, from this process's node."""
    import rclpy
    from rclpy.action import ActionClient

    from amfea_ros.transport.messages import import_actions

    work = Path(tempfile.mkdtemp(prefix="served_success_"))
    env = ros_environment(domain, "LOCALHOST", work / "ros_log")
    suite = Children(env, work / "logs")
    serve = suite.start("serve", [sys.executable, str(ROOT / "launch_scripts" / "bringup.py"), "--serve", run,
                                  "--arm", task, "--arm-steps", "500", "--domain-id", str(domain)], cwd=ROOT)
    results = []
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                      ROS_LOG_DIR=str(work / "ros_log"))
    rclpy.init()
    node = rclpy.create_node("served_success_client")
    try:
        actions = import_actions()
        client = ActionClient(node, actions.RunEpisode, "/amfea/arm/run_episode")
        deadline = time.monotonic() + timeout_s

        def spin_until(done) -> None:
            while not done() and time.monotonic() < deadline:
                if serve.poll() is not None:
                    raise RuntimeError(f"bringup --serve exited:\n{suite.log('serve')[-2000:]}")
                rclpy.spin_once(node, timeout_sec=0.05)
            if not done():
                raise TimeoutError("no result within the time allowed")

        spin_until(client.server_is_ready)
        for i in range(episodes):
            sent = client.send_goal_async(actions.RunEpisode.Goal())
            spin_until(sent.done)
            got = sent.result().get_result_async()
            spin_until(got.done)
            r = got.result().result
            results.append({"success": bool(r.success), "steps": int(r.steps), "return": float(r.episode_return),
                            "target": [r.target.point.x, r.target.point.y, r.target.point.z]})
            print(f"action episode {i + 1}/{episodes}: success {r.success}, {r.steps} steps", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        serve.send_signal(signal.SIGINT)
        suite.stop()
    return results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a finished run's folder")
    p.add_argument("--task", required=True)
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--domain-id", type=int, default=97)
    p.add_argument("--timeout", type=float, default=1800.0)
    p.add_argument("--json", default="")
    a = p.parse_args(argv)
    config = json.loads(RunPaths(a.run).config.read_text())
    from amfea_ros.core.tasks import resolve_tasks

    tasks = resolve_tasks(config["run"]["tasks"])
    k = find_task(tasks, a.task)
    policy = next(RunPaths(a.run).best.glob(f"{k:02d}_*.npz"))
    judged = subprocess.run([sys.executable, "-m", "amfea_ros.evaluate", str(policy), "--episodes",
                             str(a.episodes), "--json"], cwd=ROOT, capture_output=True, text=True, check=True)
    metaworld = json.loads(judged.stdout.strip().splitlines()[-1])["held_out_success"]
    results = action_episodes(str(Path(a.run).resolve()), a.task, a.episodes, a.domain_id, a.timeout)
    served = sum(r["success"] for r in results) / len(results)
    pooled = (served + metaworld) / 2
    se = math.sqrt(max(pooled * (1 - pooled), 1e-12) * 2 / a.episodes)
    z = (served - metaworld) / se
    print(f"{a.task}: served over RunEpisode {served:.3f}, Metaworld's evaluation {metaworld:.3f} "
          f"({a.episodes} episodes each); two-proportion z = {z:.2f} (|z| < 1.96: within binomial noise)")
    write_json(a.json, {"run": a.run, "task": a.task, "episodes": a.episodes, "served_success": served,
                        "metaworld_success": metaworld, "z": z, "within_noise": abs(z) < 1.96,
                        "action_episodes": results,
                        "command": f"python -m benchmarks.served_success {a.run} --task {a.task} --episodes "
                                   f"{a.episodes}"})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
