"""b) Whole-system env steps/s (bringup: evolver + ROS + N evaluators) against a bare multiprocess loop.

Both sides run the same seed and settings, so they evaluate exactly the same individuals with the same rollouts:
the ROS side is ``launch_scripts/bringup.py`` (evolver node, policy server, and with ``--layout pool``, bringup's
default, one evaluator node on N worker processes; with ``--layout evaluators`` N evaluator node processes, each
evaluating in itself), the bare side is ``python -m amfea_ros.runner --workers N`` (the engine and N pool
processes, no ROS). Throughput per
generation is env_steps / eval_time from each run log (eval_time: from the generation's first lease or job to its
last result); generation 0, which builds the envs, is left out. Runs alternate, so both see the same machine load.

Where the CPU goes: each side's whole-run CPU time (user + system of every process it started, from the kernel's
accounting of waited-for children), and on the ROS side each node's own, which it logs as its last line
(``nodes.common.CPU_LINE``, DDS threads included).

    python -m benchmarks.system_throughput            # MT10, P_k=10, S=150, 8 generations, 2 workers, 2 repeats
    python -m benchmarks.system_throughput --repeats 3 --json docs/results/bench_system_throughput.json

With ``--before DIR`` (a checkout of other code, e.g. ``git worktree add DIR REV``), each repeat also runs the ROS
side of DIR's code (its package first on ``PYTHONPATH``, its bringup), between the other two: a change measured
side by side with the code before it, on the same machine load.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from amfea_ros.nodes.common import cpu_seconds
from amfea_ros.runlog import RunPaths, env_steps_per_s, read_records
from amfea_ros.settings import add_setting_flags

from .common import ROOT, machine, median, table, write_json


def common_args(a, out: Path) -> list[str]:
    return ["--tasks", a.tasks, "--pop-per-task", str(a.pop_per_task), "--generations", str(a.generations),
            "--steps", str(a.steps), "--seed", str(a.seed), "--output-dir", str(out), "--checkpoint-every", "1000",
            "--held-out-episodes", "0"]  # training throughput only


def throughput(out: Path) -> tuple[list[float], float, list[dict]]:
    records = [r for r in read_records(RunPaths(out).log) if r["generation"] >= 1]
    rates = [env_steps_per_s(r) for r in records]
    whole = sum(r["env_steps"] for r in records) / sum(r["eval_time"] + r["train_time"] for r in records)
    return rates, whole, records


def revision(root: Path) -> str:
    """The commit checked out in ``root`` (its path where it is not a git checkout)."""
    found = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return found.stdout.strip() if found.returncode == 0 else str(root)


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_cpu(cmd: list[str], root: Path = ROOT) -> float:
    """Run ``cmd`` in ``root`` (its package first on the path) to its end; the CPU seconds it and every process it
    waited for used."""
    before = children_cpu()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")]))}
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=root, env=env)
    return children_cpu() - before


def node_cpu(out: Path) -> dict[str, float]:
    """Each node's CPU seconds, from the last line of its log in the run folder (evaluators summed)."""
    cpu: dict[str, float] = {}
    for log in sorted((out / "logs").glob("*.log")):
        seconds = cpu_seconds(log.read_text(errors="replace"))
        if seconds is not None:
            role = re.sub(r"[_-]?\d+$", "", log.stem)
            cpu[role] = cpu.get(role, 0.0) + seconds
    return cpu


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_setting_flags(p, {"tasks": "MT10", "pop_per_task": 10, "generations": 8, "steps": 150})
    p.add_argument("--evaluators", type=int, default=os.cpu_count() or 1)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--domain-id", type=int, default=90)
    p.add_argument("--shm", action="store_true", help="bringup with the large shared-memory profile")
    p.add_argument("--layout", choices=("pool", "evaluators"), default="pool",
                   help="pool: bringup's default, one evaluator on --evaluators worker processes; evaluators: that "
                        "many evaluator nodes, each evaluating in its own process")
    p.add_argument("--before", default="", metavar="DIR",
                   help="also run the ROS side of the code checked out in DIR, side by side (ros_before)")
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    a = p.parse_args(argv)
    sides = ["bare", "ros"] + (["ros_before"] if a.before else [])
    rates: dict[str, list[float]] = {name: [] for name in sides}
    whole: dict[str, list[float]] = {name: [] for name in sides}
    cpu: dict[str, list[float]] = {name: [] for name in sides}  # CPU seconds of the whole run, every process
    nodes: list[dict[str, float]] = []
    layout = (["--workers", str(a.evaluators)] if a.layout == "pool" else ["--evaluators", str(a.evaluators)])

    def ros_cmd(root: Path, out: Path) -> list[str]:
        return [sys.executable, str(root / "launch_scripts" / "bringup.py"), *common_args(a, out), *layout,
                "--domain-id", str(a.domain_id), "--quiet", *(["--shm"] if a.shm else [])]

    with tempfile.TemporaryDirectory(prefix="amfea_sys_") as tmp:
        for rep in range(a.repeats):
            outs = {name: Path(tmp) / f"{name}{rep}" for name in sides}
            cpu["bare"].append(timed_cpu([sys.executable, "-m", "amfea_ros.runner", *common_args(a, outs["bare"]),
                                          "--workers", str(a.evaluators)]))
            if a.before:  # between the two others: neither gains from running next to it
                before = Path(a.before).resolve()
                cpu["ros_before"].append(timed_cpu(ros_cmd(before, outs["ros_before"]), before))
            cpu["ros"].append(timed_cpu(ros_cmd(ROOT, outs["ros"])))
            nodes.append(node_cpu(outs["ros"]))
            fitness, measured = {}, {}
            for name, out in outs.items():
                measured[name], w, records = throughput(out)
                rates[name] += measured[name]
                whole[name].append(w)
                fitness[name] = [r["best_fitness"] for r in records]
            same = all(f == fitness["bare"] for f in fitness.values())
            print(f"repeat {rep}: " + ", ".join(f"{name} {median(measured[name]):.0f}" for name in sides)
                  + f" env steps/s; identical fitness in every log: {same}", flush=True)
    rows = [(name, len(rates[name]), median(rates[name]), float(np.min(rates[name])), median(whole[name]))
            for name in sides]
    print()
    layout = "workers of one evaluator" if a.layout == "pool" else "evaluator processes"
    print(f"machine: {machine()}; {a.tasks}, P_k={a.pop_per_task}, S={a.steps}, E=1, {a.evaluators} {layout}, "
          f"generations 1..{a.generations}, {a.repeats} repeats{', SHM' if a.shm else ''}")
    print(table(["system", "generations", "median env steps/s (eval phase)", "min", "env steps/s incl. train"],
                rows))
    print(f"\nROS / bare: {rows[1][2] / rows[0][2]:.3f} (eval phase), {rows[1][4] / rows[0][4]:.3f} (incl. train); "
          "target >= 0.95")
    if a.before:
        print(f"the code before ({revision(Path(a.before))}) / bare: {rows[2][2] / rows[0][2]:.3f} (eval phase), "
              f"{rows[2][4] / rows[0][4]:.3f} (incl. train); ROS / before: {rows[1][2] / rows[2][2]:.3f} (eval phase)")
    node_median = {role: median([n.get(role, 0.0) for n in nodes]) for role in sorted({r for n in nodes for r in n})}
    print(f"CPU s per run (median): bare {median(cpu['bare']):.1f}, ros {median(cpu['ros']):.1f}; ros by node: "
          + ", ".join(f"{role} {seconds:.1f}" for role, seconds in node_median.items()))
    write_json(a.json, {
        "tasks": a.tasks, "pop_per_task": a.pop_per_task, "steps": a.steps, "generations": a.generations,
        "evaluators": a.evaluators, "layout": a.layout, "repeats": a.repeats, "shm": a.shm, "rates": rates,
        "whole": whole,
        "median_rate": {n: median(rates[n]) for n in rates}, "ratio_eval_phase": rows[1][2] / rows[0][2],
        "ratio_incl_train": rows[1][4] / rows[0][4], "cpu_s": cpu, "node_cpu_s": nodes,
        **({"before": revision(Path(a.before)), "ratio_before_eval_phase": rows[2][2] / rows[0][2],
            "ratio_before_incl_train": rows[2][4] / rows[0][4]} if a.before else {}),
        "median_cpu_s": {n: median(cpu[n]) for n in cpu}, "median_node_cpu_s": node_median})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
