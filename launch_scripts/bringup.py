#!/usr/bin/env python3
"""Start the amfea_ros suite as separate processes: evolver, N evaluators, policy server, optional simulated arm.

    python launch_scripts/bringup.py                      # short MT10 demo (~5 minutes on 2 cores)
    python launch_scripts/bringup.py --tasks MT10 --pop-per-task 60 --generations 200 --evaluators 8
    python launch_scripts/bringup.py --arm reach-v3       # also drive a simulated arm with the best reach policy

Every flag of the run is a setting of amfea_ros/settings.py (the same names as the runner's flags and the evolver's
ROS parameters). The graph runs on ROS_DOMAIN_ID 42 with LOCALHOST discovery unless --domain-id / --discovery say
otherwise; more evaluators can join from another shell with the same settings:

    ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python -m amfea_ros.nodes.evaluator
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from amfea_ros.processes import Children, ros_environment  # noqa: E402
from amfea_ros.runlog import read_records  # noqa: E402
from amfea_ros.settings import NODE_SETTINGS, PACKAGE_YAML, RUN_SECTIONS, add_arguments, parse  # noqa: E402
from amfea_ros.tools import build_interfaces  # noqa: E402
from amfea_ros.transport.messages import BUILD_HINT, available  # noqa: E402


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    # The defaults are a short demo: MT10, 10 individuals per task, 60 generations of 150-step episodes (~5 min).
    add_arguments(p, (*RUN_SECTIONS, "transport"), ("fast_env",))
    p.add_argument("--evaluators", type=int, default=os.cpu_count() or 1, help="evaluator processes (default: cores)")
    p.add_argument("--arm", metavar="TASK", default=None, help="start a simulated arm on TASK driven by the policy")
    p.add_argument("--no-policy-server", action="store_true")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("AMFEA_DOMAIN_ID", 42)))
    p.add_argument("--discovery", default="LOCALHOST", choices=["LOCALHOST", "SUBNET", "SYSTEM_DEFAULT", "OFF"],
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE (SUBNET lets evaluators on other hosts join)")
    p.add_argument("--shm", action="store_true",
                   help="use the package's large shared-memory Fast DDS profile (transport/fastdds_shm.xml)")
    p.add_argument("--quiet", action="store_true", help="no per-generation progress lines")
    return parse(p, argv)


def ros_value(value) -> str:
    """A parameter value as ``-p name:=value`` expects it (YAML): booleans lower case, strings quoted."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def node_cmd(module: str, params: dict) -> list[str]:
    cmd = [sys.executable, "-m", f"amfea_ros.nodes.{module}", "--ros-args", "--params-file", PACKAGE_YAML]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={ros_value(value)}"]
    return cmd


def show_progress(log_path: Path, shown: int, started: float) -> int:
    records = read_records(log_path)
    for r in records[shown:]:
        rate = r["env_steps"] / max(r.get("eval_time", 0.0), 1e-9)
        succ = "".join("#" if s > 0 else "." for s in r["best_success"])
        print(f"[{time.monotonic() - started:7.1f}s] gen {r['generation']:4d}  {rate:7.0f} env steps/s  "
              f"{r['evaluations'] / max(r.get('eval_time', 0.0), 1e-9):6.1f} evals/s  "
              f"training success {sum(s > 0 for s in r['best_success'])}/{len(r['best_success'])} [{succ}] "
              f"{sum(r['best_success']) / len(r['best_success']):.2f}"
              + (f"  held-out success {r['held_out_success']:.2f}" if "held_out_success" in r else ""), flush=True)
    return len(records)


def main(argv=None) -> int:
    settings, a = parse_args(argv)
    out = Path(settings.run.output_dir).resolve()
    settings = settings.updated(output_dir=str(out))
    flat = settings.flat()
    out.mkdir(parents=True, exist_ok=True)
    log_dir = out / "logs"
    log_dir.mkdir(exist_ok=True)
    if not available():
        print(f"amfea_msgs is not built in this environment; building it now ({BUILD_HINT}) ...", flush=True)
        build_interfaces.build()
    env = ros_environment(a.domain_id, a.discovery, out / "ros_log", shm=a.shm)
    suite = Children(env, log_dir)
    interrupted = []
    signal.signal(signal.SIGINT, lambda *_: interrupted.append(signal.SIGINT))
    signal.signal(signal.SIGTERM, lambda *_: interrupted.append(signal.SIGTERM))

    started = time.monotonic()
    for i in range(a.evaluators):
        suite.start(f"evaluator_{i}", node_cmd("evaluator", {"evaluator_id": f"evaluator_{i}",
                                                             "fast_env": settings.evaluator.fast_env}))
    if not a.no_policy_server:
        suite.start("policy_server", node_cmd("policy_server", {}))
    if a.arm:
        suite.start("arm_sim", node_cmd("arm_sim", {"task": a.arm, "seed": settings.run.seed,
                                                    "steps": settings.evaluation.steps}))
    evolver = suite.start("evolver", node_cmd("evolver", {name: flat[name] for name in NODE_SETTINGS["evolver"]}))
    (out / "pids.json").write_text(json.dumps({"bringup": os.getpid(),
                                               **{n: p.pid for n, p in suite.procs.items()}}))
    print(f"amfea_ros: evolver + {a.evaluators} evaluators{' + policy server' if not a.no_policy_server else ''}"
          f"{' + arm on ' + a.arm if a.arm else ''} on ROS_DOMAIN_ID={a.domain_id} ({a.discovery}); "
          f"logs in {log_dir}", flush=True)
    if a.arm:
        print(f"command the arm's goal (frame world, metres; within the task's goal space) from a shell with "
              f"ROS_DOMAIN_ID={a.domain_id}:\n  ros2 topic pub --once --qos-durability transient_local "
              f"--qos-reliability reliable /amfea/arm/goal geometry_msgs/msg/PointStamped "
              f"'{{header: {{frame_id: world}}, point: {{x: 0.05, y: 0.85, z: 0.2}}}}'", flush=True)
    shown = 0
    while evolver.poll() is None and not interrupted:
        if not a.quiet:
            shown = show_progress(out / "run_log.jsonl", shown, started)
        time.sleep(0.5)
    if not a.quiet:
        show_progress(out / "run_log.jsonl", shown, started)
    stop_started = time.monotonic()
    codes = suite.stop()
    if interrupted:
        print(f"interrupted by {signal.Signals(interrupted[0]).name}; stopped {len(codes)} processes in "
              f"{time.monotonic() - stop_started:.1f} s (exit codes {codes}); checkpoint in {out}", flush=True)
        return 128 + int(interrupted[0])  # 130 for SIGINT (Ctrl-C), 143 for SIGTERM
    code = codes["evolver"]
    summary_path = out / "summary.json"
    if code != 0 or not summary_path.exists():
        print(f"the evolver failed (exit {code}); see {log_dir / 'evolver.log'}", file=sys.stderr)
        return code or 1
    summary = json.loads(summary_path.read_text())
    held = summary.get("held_out_success_per_task") or [None] * len(summary["tasks"])
    print(f"\nsummary: training success (training goals) and held-out success (Metaworld's own evaluation, "
          f"{summary.get('held_out_episodes', 0)} episodes per task on goals training never used)")
    for task, fit, suc, ho in zip(summary["tasks"], summary["best_fitness"], summary["best_success"], held):
        print(f"  {task:32s} best fitness {fit:9.1f}  training {suc:.2f}  held-out "
              f"{'—' if ho is None else f'{ho:.2f}'}")
    held_out = summary.get("held_out_success")
    print(f"  training success {summary['training_success']:.2f}, held-out success "
          f"{'—' if held_out is None else f'{held_out:.2f}'} after {summary['generations']} generations, "
          f"{summary['env_steps_total']} env steps, {time.monotonic() - started:.0f} s")
    try:
        from amfea_ros.figures import render

        figures = render(out)
        print(f"figures: {', '.join(str(f) for f in figures)}")
    except ImportError:
        print("figures: matplotlib is not installed (pip install -e '.[analysis]'), none written")
    print(f"results: {out} (run_log.jsonl, checkpoint, best/, summary.json, figures/, logs/)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
