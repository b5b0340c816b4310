"""CPU that a node uses while it waits for work, against its ``idle_wait_s``.

An idle node's spin loop waits up to ``idle_wait_s`` for events; every wait builds rclpy's wait set again, which
costs CPU that evaluators on the same cores would otherwise have (an evaluator between leases, the policy server
and the evolver for a whole run). Each node is started alone on its own domain, left to settle, and its process
CPU time (user + system, from /proc) read over a window; then it is stopped by its PID.

    python -m benchmarks.idle_cpu                        # evaluator, policy server; 0.01, 0.05, 0.25 s; 10 s
    python -m benchmarks.idle_cpu --json docs/results/bench_idle_cpu.json
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.processes import ros_environment
from amfea_ros.settings import SPECS

from .common import ROOT, median, table, write_json

NODES = ("evaluator", "policy_server")
WAITS = (0.01, 0.05, SPECS["idle_wait_s"].default)


def process_cpu(pid: int) -> float:
    """User + system CPU seconds of a running process."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle_share(node: str, wait: float, domain: int, tmp: Path, settle_s: float, window_s: float) -> float:
    """The share of one core that ``node`` uses while idle with ``idle_wait_s`` = ``wait``."""
    env = {**os.environ, **ros_environment(domain, "LOCALHOST", tmp / "ros_log"),
           auth.KEY_ENV: str(auth.create_key(tmp / f"{domain}.key"))}
    log = (tmp / f"{node}_{domain}.log").open("w")
    proc = subprocess.Popen([sys.executable, "-m", f"amfea_ros.nodes.{node}", "--ros-args", "-p",
                             f"idle_wait_s:={wait}"], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        time.sleep(settle_s)  # imports and discovery; a benchmark, not a test: the window below is what counts
        if proc.poll() is not None:
            raise RuntimeError(f"{node} exited with {proc.returncode}: {(tmp / f'{node}_{domain}.log').read_text()}")
        before, started = process_cpu(proc.pid), time.monotonic()
        time.sleep(window_s)
        return (process_cpu(proc.pid) - before) / (time.monotonic() - started)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--window-s", type=float, default=10.0)
    p.add_argument("--settle-s", type=float, default=6.0)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--domain-id", type=int, default=140)
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    a = p.parse_args(argv)
    shares: dict[str, dict[str, list[float]]] = {n: {str(w): [] for w in WAITS} for n in NODES}
    with tempfile.TemporaryDirectory(prefix="amfea_idle_") as tmp:
        for rep in range(a.repeats):
            for node in NODES:
                for i, wait in enumerate(WAITS):  # alternating, so every setting sees the same machine load
                    share = idle_share(node, wait, a.domain_id + i, Path(tmp), a.settle_s, a.window_s)
                    shares[node][str(wait)].append(share)
                    print(f"repeat {rep}: {node} idle_wait_s {wait}: {100 * share:.2f} % of a core", flush=True)
    default = str(SPECS["idle_wait_s"].default)
    rows = [(node, wait, f"{100 * median(values):.2f} %", f"{median(values) / median(shares[node][default]):.1f}")
            for node in NODES for wait, values in shares[node].items()]
    print()
    print(table(["node", "idle_wait_s", "CPU while idle (median, share of one core)", "against the default"], rows))
    write_json(a.json, {"window_s": a.window_s, "repeats": a.repeats, "default": SPECS["idle_wait_s"].default,
                        "share_of_a_core": shares,
                        "median": {n: {w: median(v) for w, v in by.items()} for n, by in shares.items()}})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
