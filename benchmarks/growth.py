"""f) Growth: per-generation cost for MT10 against MT50, and memory per evaluator process.

Both suites run through the runner (the same engine and evaluation code the ROS suite uses, on a process pool) with
the same P_k, S and E; per-generation eval_time and train_time come from the run logs (generation 0, which builds
the envs, is left out). If cost is linear in K * P_k * S, the MT50 / MT10 ratio is 5. Memory: an evaluator-like
process (rclpy and the interface types imported, as in the evaluator node) builds and runs every env of the suite;
its resident set size is read from /proc after each suite.

    python -m benchmarks.growth --json docs/results/bench_growth.json   # P_k = 4, S = 100, 4 generations, 2 workers
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from amfea_ros.runlog import RunPaths, read_records
from amfea_ros.settings import add_setting_flags

from .common import ROOT, machine, median, table, write_json


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def memory_probe() -> int:
    from amfea_ros.core import MT10, MT50, UnifiedSpace, architecture
    from amfea_ros.envs import EvalSettings, TaskEvaluator

    out = {"start": rss_mb()}
    try:
        import rclpy  # noqa: F401

        from amfea_ros.transport.messages import import_messages

        import_messages()
    except Exception:  # a probe without ROS still measures the envs
        pass
    out["imports"] = rss_mb()
    evaluator = TaskEvaluator(EvalSettings(steps=50))
    for name, suite in (("MT10", MT10), ("MT50", MT50)):
        for task in suite:
            space = UnifiedSpace([architecture(task)])
            evaluator.evaluate(task, architecture(task), space.decode_flat(np.full(space.dim, 0.5), 0))
        out[name] = rss_mb()
    print(json.dumps(out))
    return 0


def run_suite(suite: str, args, out: Path) -> list[dict]:
    cmd = [sys.executable, "-m", "amfea_ros.runner", "--tasks", suite, "--pop-per-task", str(args.pop_per_task),
           "--generations", str(args.generations), "--steps", str(args.steps), "--episodes", "1",
           "--workers", str(args.workers), "--output-dir", str(out), "--checkpoint-every", "1000",
           "--held-out-episodes", "0"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return [r for r in read_records(RunPaths(out).log) if r["generation"] >= 1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--role", choices=["main", "memory"], default="main")
    add_setting_flags(p, {"pop_per_task": 4, "generations": 4, "steps": 100, "workers": 2})
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    a = p.parse_args(argv)
    if a.role == "memory":
        return memory_probe()
    rows, per_unit = [], {}
    with tempfile.TemporaryDirectory(prefix="amfea_growth_") as tmp:
        for suite in ("MT10", "MT50"):
            records = run_suite(suite, a, Path(tmp) / suite)
            k = len(records[0]["best_success"])
            units = k * a.pop_per_task * a.steps
            ev, tr = median([r["eval_time"] for r in records]), median([r["train_time"] for r in records])
            per_unit[suite] = ev / units
            rows.append((suite, k, k * a.pop_per_task, ev, tr, ev / units * 1e6))
            print(f"{suite}: eval {ev:.2f} s, train {tr:.3f} s per generation", flush=True)
    probe = subprocess.run([sys.executable, "-m", "benchmarks.growth", "--role", "memory"], check=True,
                           capture_output=True, text=True, cwd=ROOT)
    mem = json.loads(probe.stdout.strip().splitlines()[-1])
    print()
    print(f"machine: {machine()}; P_k={a.pop_per_task}, S={a.steps}, E=1, {a.workers} workers, "
          f"median over generations 1..{a.generations - 1}")
    print(table(["suite", "K", "population", "eval_time s/gen", "train_time s/gen", "eval µs per (K*P_k*S)"],
                rows))
    ratio = rows[1][3] / rows[0][3]
    print(f"\nMT50 / MT10 eval_time per generation: {ratio:.2f} (linear in K*P_k*S: 5.00); "
          f"per unit {per_unit['MT50'] / per_unit['MT10']:.2f}")
    print(table(["evaluator process", "RSS MB"], [
        ("after Python start", mem["start"]), ("+ rclpy, interfaces, amfea_ros", mem["imports"]),
        ("+ all 10 MT10 envs built and run", mem["MT10"]), ("+ all 50 MT50 envs (60 total)", mem["MT50"]),
    ]))
    print(f"per cached env: {(mem['MT50'] - mem['MT10']) / 50:.1f} MB")
    keys = ("suite", "tasks", "population", "eval_s", "train_s", "eval_us_per_unit")
    write_json(a.json, {"pop_per_task": a.pop_per_task, "steps": a.steps, "generations": a.generations,
                        "workers": a.workers, "rows": [dict(zip(keys, row)) for row in rows], "rss_mb": mem})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
