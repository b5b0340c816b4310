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


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_cpu(cmd: list[str]) -> float:
    """Run ``cmd`` to its end; the CPU seconds it and every process it waited for used."""
    before = children_cpu()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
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
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    a = p.parse_args(argv)
    rates = {"bare": [], "ros": []}
    whole = {"bare": [], "ros": []}
    cpu = {"bare": [], "ros": []}  # CPU seconds of the whole run, every process
    nodes: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="amfea_sys_") as tmp:
        for rep in range(a.repeats):
            bare_out, ros_out = Path(tmp) / f"bare{rep}", Path(tmp) / f"ros{rep}"
            cpu["bare"].append(timed_cpu([sys.executable, "-m", "amfea_ros.runner", *common_args(a, bare_out),
                                          "--workers", str(a.evaluators)]))
            layout = (["--workers", str(a.evaluators)] if a.layout == "pool" else ["--evaluators", str(a.evaluators)])
            cmd = [sys.executable, str(ROOT / "launch_scripts" / "bringup.py"), *common_args(a, ros_out), *layout,
                   "--domain-id", str(a.domain_id), "--quiet"]
            cpu["ros"].append(timed_cpu(cmd + (["--shm"] if a.shm else [])))
            nodes.append(node_cpu(ros_out))
            for name, out in (("bare", bare_out), ("ros", ros_out)):
                r, w, records = throughput(out)
                rates[name] += r
                whole[name].append(w)
            same = [b["best_fitness"] for b in throughput(bare_out)[2]] == [
                r["best_fitness"] for r in throughput(ros_out)[2]]
            print(f"repeat {rep}: bare {median(rates['bare'][-len(r):]):.0f}, ros {median(rates['ros'][-len(r):]):.0f}"
                  f" env steps/s; identical fitness in both logs: {same}", flush=True)
    rows = [(name, len(rates[name]), median(rates[name]), float(np.min(rates[name])), median(whole[name]))
            for name in ("bare", "ros")]
    print()
    layout = "workers of one evaluator" if a.layout == "pool" else "evaluator processes"
    print(f"machine: {machine()}; {a.tasks}, P_k={a.pop_per_task}, S={a.steps}, E=1, {a.evaluators} {layout}, "
          f"generations 1..{a.generations}, {a.repeats} repeats{', SHM' if a.shm else ''}")
    print(table(["system", "generations", "median env steps/s (eval phase)", "min", "env steps/s incl. train"],
                rows))
    print(f"\nROS / bare: {rows[1][2] / rows[0][2]:.3f} (eval phase), {rows[1][4] / rows[0][4]:.3f} (incl. train); "
          "target >= 0.95")
    node_median = {role: median([n.get(role, 0.0) for n in nodes]) for role in sorted({r for n in nodes for r in n})}
    print(f"CPU s per run (median): bare {median(cpu['bare']):.1f}, ros {median(cpu['ros']):.1f}; ros by node: "
          + ", ".join(f"{role} {seconds:.1f}" for role, seconds in node_median.items()))
    write_json(a.json, {
        "tasks": a.tasks, "pop_per_task": a.pop_per_task, "steps": a.steps, "generations": a.generations,
        "evaluators": a.evaluators, "layout": a.layout, "repeats": a.repeats, "shm": a.shm, "rates": rates,
        "whole": whole,
        "median_rate": {n: median(rates[n]) for n in rates}, "ratio_eval_phase": rows[1][2] / rows[0][2],
        "ratio_incl_train": rows[1][4] / rows[0][4], "cpu_s": cpu, "node_cpu_s": nodes,
        "median_cpu_s": {n: median(cpu[n]) for n in cpu}, "median_node_cpu_s": node_median})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
