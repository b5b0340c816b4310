"""g) The demo's wall-clock time: bringup with no flags against bringup with ``--preset efficient_demo``.

Each side is the whole of what a user waits for, ``launch_scripts/bringup.py`` from its start to its exit: the nodes
starting, the generations, the validation where the preset has one, the final held-out evaluation by Metaworld's
protocol (50 episodes per task) and the figures. Sides alternate within every repeat, so both see the same machine
load; each cell is the median over repeats. Held-out success and env steps come from each run's ``summary.json``.
The demo's budget is 5 minutes of wall-clock time on 2 cores (docs/performance.md, g).

    python -m benchmarks.demo_wall --json docs/results/bench_demo_wall.json          # 1 repeat, seed 0
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.runlog import RunPaths

from .common import ROOT, machine, median, table, write_json

SIDES = {"defaults": [], "efficient_demo": ["--preset", "efficient_demo"]}
"""The bringup flags of each side (the defaults: no flag at all)."""


def timed_run(flags: list[str], out: Path, domain_id: int, seed: int) -> dict:
    """One bringup run to its end: its wall-clock seconds and what its summary says."""
    cmd = [sys.executable, str(ROOT / "launch_scripts" / "bringup.py"), *flags, "--seed", str(seed),
           "--output-dir", str(out), "--domain-id", str(domain_id), "--quiet"]
    start = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    wall = time.monotonic() - start
    summary = json.loads(RunPaths(out).summary.read_text())
    return {"wall_s": wall, "held_out_success": summary["held_out_success"],
            "env_steps_total": summary["env_steps_total"],
            "held_out_env_steps_total": summary["held_out_env_steps_total"]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--domain-id", type=int, default=89)
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    a = p.parse_args(argv)
    if a.repeats < 1:
        p.error("--repeats must be at least 1")
    runs: dict[str, list[dict]] = {side: [] for side in SIDES}
    with tempfile.TemporaryDirectory(prefix="amfea_demo_") as tmp:
        for rep in range(a.repeats):
            order = list(SIDES.items())
            for side, flags in order if rep % 2 == 0 else order[::-1]:  # alternating: each side goes first as often
                runs[side].append(timed_run(flags, Path(tmp) / f"{side}{rep}", a.domain_id, a.seed))
                r = runs[side][-1]
                print(f"repeat {rep} {side}: {r['wall_s']:.0f} s, held-out success {r['held_out_success']:.3f}",
                      flush=True)
    medians = {side: {k: median([r[k] for r in rs]) for k in rs[0]} for side, rs in runs.items()}
    print()
    print(f"machine: {machine()}; seed {a.seed}, {a.repeats} repeats")
    print(table(["bringup", "wall s", "held-out success", "env steps (training)"],
                [(side, f"{m['wall_s']:.0f}", f"{m['held_out_success']:.3f}", f"{m['env_steps_total']:,.0f}")
                 for side, m in medians.items()]))
    write_json(a.json, {"seed": a.seed, "repeats": a.repeats, "flags": SIDES, "runs": runs, "median": medians})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
