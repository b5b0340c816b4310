"""The paper's evaluation budget through the ROS suite: evaluations far longer than every timeout, and a stop in the
middle of one.

    python -m benchmarks.paper_budget            # both parts; writes docs/results/bench_paper_budget.json

1. Runs ``bringup.py --tasks reach-v3,push-v3 --goals random --episodes 300 --steps 200 --pop-per-task 2
   --generations 1`` (one individual = 60,000 env steps, far longer than ``evaluator_timeout_s`` = 5 s) to the end
   and reads from its run log and summary how many leases were withdrawn, individuals re-leased and replies rejected.
2. Starts it again, sends SIGINT to bringup while generation 0 is being evaluated, and measures how long bringup
   takes to exit, its exit code, every child's exit code (-9 would mean SIGKILL) and the Fast DDS memory segments
   left in /dev/shm.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.orchestration.processes import ros_environment
from amfea_ros.runlog import RunPaths

from .common import ROOT, machine

COMMAND = ["--tasks", "reach-v3,push-v3", "--goals", "random", "--episodes", "300", "--steps", "200",
           "--pop-per-task", "2", "--generations", "1"]


def shm_segments() -> set[str]:
    if not os.path.isdir("/dev/shm"):
        return set()
    return {f for f in os.listdir("/dev/shm")
            if ("fastrtps_" in f and "fastrtps_port" not in f) or "fast_datasharing" in f}


def start(out: Path, domain: int, log: Path) -> subprocess.Popen:
    env = ros_environment(domain, "LOCALHOST", out.parent / "ros_log")
    with open(log, "w") as f:
        return subprocess.Popen([sys.executable, str(ROOT / "launch_scripts" / "bringup.py"), *COMMAND,
                                 "--evaluators", "2", "--domain-id", str(domain), "--output-dir", str(out)],
                                env=env, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)


def complete_run(tmp: Path, domain: int) -> dict:
    out, log = tmp / "complete", tmp / "complete.log"
    started = time.monotonic()
    code = start(out, domain, log).wait(timeout=3600)
    wall = time.monotonic() - started
    records = [json.loads(line) for line in RunPaths(out).log.read_text().splitlines()]
    summary = json.loads(RunPaths(out).summary.read_text())
    evolver = (out / "logs" / "evolver.log").read_text()
    return {"exit_code": code, "wall_s": wall, "generations": summary["generations"],
            "env_steps_total": summary["env_steps_total"],
            "withdrawn_lease_warnings": len(re.findall(r"lease \d+ of \S+ (withdrawn|lost|timed out)", evolver)),
            "reassigned": summary.get("reassigned", 0), "rejected": summary.get("rejected", {}),
            "rejected_unknown_lease": evolver.count("rejected (unknown_lease"),
            "held_out_success": summary.get("held_out_success"),
            "max_eval_time_s": max(r["eval_time"] for r in records)}


def interrupted_run(tmp: Path, domain: int) -> dict:
    out, log = tmp / "interrupted", tmp / "interrupted.log"
    before = shm_segments()
    proc = start(out, domain, log)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and "ready" not in _read(out / "logs" / "evaluator_0.log"):
        time.sleep(0.2)
    time.sleep(5.0)  # into generation 0's first evaluations (each individual takes tens of seconds)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=60)
    took = time.monotonic() - sent
    text = log.read_text()
    codes = re.search(r"exit codes (\{.*?\})", text)
    children = json.loads(codes.group(1).replace("'", '"')) if codes else {}
    return {"exit_code": code, "stop_s": took, "children_exit_codes": children,
            "sigkilled": [n for n, c in children.items() if c == -9],
            "shm_segments_left": sorted(shm_segments() - before)}


def _read(path: Path) -> str:
    return path.read_text(errors="replace") if path.exists() else ""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", default=str(ROOT / "docs" / "results" / "bench_paper_budget.json"))
    p.add_argument("--domain-id", type=int, default=89)
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="amfea_paper_budget_") as tmp:
        complete = complete_run(Path(tmp), a.domain_id)
        print(json.dumps(complete, indent=1), flush=True)
        interrupted = interrupted_run(Path(tmp), a.domain_id)
        print(json.dumps(interrupted, indent=1), flush=True)
    result = {"machine": machine(), "command": "python launch_scripts/bringup.py " + " ".join(COMMAND),
              "complete": complete, "interrupted": interrupted}
    Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    ok = (complete["exit_code"] == 0 and complete["rejected_unknown_lease"] == 0
          and interrupted["exit_code"] == 130 and interrupted["stop_s"] <= 5.0 and not interrupted["sigkilled"]
          and not interrupted["shm_segments_left"])
    print(f"paper budget: completed with {complete['rejected_unknown_lease']} withdrawn-lease rejections in "
          f"{complete['wall_s']:.0f} s; Ctrl-C stopped everything in {interrupted['stop_s']:.2f} s, exit "
          f"{interrupted['exit_code']}, children {interrupted['children_exit_codes']}; "
          f"{'all targets met' if ok else 'TARGET MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
