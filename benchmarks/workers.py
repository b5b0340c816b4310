"""One evaluator on 2 worker processes against two evaluators evaluating in their own processes, on the same run.

    python -m benchmarks.workers --repeats 2 --json docs/results/bench_workers.json

bringup runs the same run (MT10, P_k 10, 10 generations of 150-step episodes, no held-out evaluation) with
``--evaluators 1 --workers 2`` (one DDS participant) and with ``--evaluators 2`` (two participants, each evaluating
in its own process), sides alternating within every repeat. It checks that both give the same run log (every
record but its timings and who evaluated what) and prints the wall-time ratio, from bringup's start to its exit
(median over repeats).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.runlog import DEPLOYMENT_KEYS, RunPaths, read_records

from .common import ROOT, median, table, write_json

SIDES = {"1 evaluator, 2 workers": ["--evaluators", "1", "--workers", "2"],
         "2 evaluators, in process": ["--evaluators", "2"]}
RUN = ["--tasks", "MT10", "--pop-per-task", "10", "--generations", "10", "--steps", "150", "--held-out-episodes", "0",
       "--no-bag", "--no-policy-server", "--quiet"]


def timed_run(flags: list[str], out: Path, domain_id: int) -> tuple[float, list[dict]]:
    cmd = [sys.executable, str(ROOT / "launch_scripts" / "bringup.py"), *RUN, *flags, "--output-dir", str(out),
           "--domain-id", str(domain_id)]
    start = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    records = [{k: v for k, v in r.items() if k not in DEPLOYMENT_KEYS} for r in read_records(RunPaths(out).log)]
    return time.monotonic() - start, records


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--domain-id", type=int, default=123)
    p.add_argument("--json", default="")
    a = p.parse_args(argv)
    walls: dict[str, list[float]] = {side: [] for side in SIDES}
    logs: dict[str, list] = {}
    with tempfile.TemporaryDirectory(prefix="amfea_workers_") as tmp:
        for rep in range(a.repeats):
            order = list(SIDES.items())
            for side, flags in order if rep % 2 == 0 else order[::-1]:
                wall, records = timed_run(flags, Path(tmp) / f"{list(SIDES).index(side)}_{rep}", a.domain_id)
                walls[side].append(wall)
                logs.setdefault(side, records)
                print(f"repeat {rep} {side}: {wall:.1f} s, {len(records)} generations", flush=True)
    same = len({repr(r) for r in logs.values()}) == 1
    ratio = median(walls["1 evaluator, 2 workers"]) / median(walls["2 evaluators, in process"])
    print(table(["side", "wall s (median)"], [[side, median(w)] for side, w in walls.items()]))
    print(f"run logs identical: {same}; wall time, one evaluator on 2 workers / two evaluators: {ratio:.3f}")
    write_json(a.json, {"command": "python -m benchmarks.workers " + " ".join(argv or sys.argv[1:]),
                        "run": RUN, "sides": SIDES, "walls": walls, "median_wall_s": {s: median(w) for s, w in
                                                                                       walls.items()},
                        "run_logs_identical": same, "ratio": ratio, "repeats": a.repeats})
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
