"""Where a run's CPU goes, by process and by thread, over a window of its steady state.

Runs a command that writes a run folder (bringup, or the bare runner), waits until the folder's run log has reached
``--from-generation``, then reads the kernel's CPU accounting (``/proc/<pid>/task/<tid>/stat``) of every process the
command started, and of each of their threads, at both ends of a ``--window`` of seconds: the cores each used, and
their context switches and minor page faults a second. What it shows is the share of the cores that each node and
each worker had while the run stepped MuJoCo, which the whole run's CPU seconds (``benchmarks.system_throughput``)
mix with start-up.

    python -m benchmarks.cpu_window --out /tmp/w --json w.json -- python launch_scripts/bringup.py --tasks MT10 \\
        --pop-per-task 10 --generations 30 --steps 150 --seed 0 --output-dir /tmp/w --checkpoint-every 1000 \\
        --held-out-episodes 0 --workers 2 --quiet
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from amfea_ros.runlog import RunPaths, read_records

from .common import write_json

HZ = os.sysconf("SC_CLK_TCK")


def _stat(path: str) -> tuple[str, list[str]] | None:
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    return text[text.index("(") + 1:text.rindex(")")], text.rsplit(")", 1)[1].split()


def descendants(root: int) -> list[int]:
    """``root`` and every process below it."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (stat := _stat(f"/proc/{entry}/stat")) is not None:
            children.setdefault(int(stat[1][1]), []).append(int(entry))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, []))
    return out


def sample(pid: int) -> dict | None:
    """A process's command line and, per thread, its name, CPU seconds, context switches and minor page faults."""
    try:
        command = Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ").strip()
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return None
    threads = {}
    for tid in tids:
        stat = _stat(f"/proc/{pid}/task/{tid}/stat")
        if stat is None:
            continue
        switches = [0, 0]
        try:
            for line in Path(f"/proc/{pid}/task/{tid}/status").read_text().splitlines():
                if line.startswith("voluntary_ctxt_switches"):
                    switches[0] = int(line.split()[1])
                elif line.startswith("nonvoluntary_ctxt_switches"):
                    switches[1] = int(line.split()[1])
        except OSError:
            pass
        threads[tid] = {"name": stat[0], "cpu_s": (int(stat[1][11]) + int(stat[1][12])) / HZ, "switches": switches,
                        "minor_faults": int(stat[1][7])}
    return {"command": command, "threads": threads}


ABSOLUTE_PATH = re.compile(r"(?<![\w.])/(?:[\w.+-]+/)*([\w.+-]+)")


def portable(command: str) -> str:
    """``command`` with each absolute path cut to its last part (a result names no folder of the machine)."""
    return ABSOLUTE_PATH.sub(lambda m: m.group(1), command)


def role(command: str) -> str:
    """A short name for a process of the suite."""
    for word in ("evolver", "evaluator", "policy_server", "recorder", "arm_sim", "runner", "bringup"):
        if word in command:
            return word
    if "multiprocessing.spawn" in command:
        return "worker"
    if "resource_tracker" in command:
        return "resource_tracker"
    return command.split()[0] if command else "?"


def generation(out: Path) -> int:
    try:
        records = read_records(RunPaths(out).log)
    except (OSError, ValueError):
        return -1
    return max((r["generation"] for r in records), default=-1)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="the run folder the command writes (its run log is watched)")
    p.add_argument("--from-generation", type=int, default=3, help="start the window once this generation is logged")
    p.add_argument("--window", type=float, default=20.0, help="seconds")
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- then the command")
    a = p.parse_args(argv)
    command = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not command:
        p.error("give the command after --")
    out = Path(a.out)
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    try:
        while generation(out) < a.from_generation:
            if proc.poll() is not None:
                raise SystemExit(f"the command ended (exit {proc.returncode}) before generation {a.from_generation}")
            time.sleep(0.1)
        first_generation = generation(out)
        before = {pid: sample(pid) for pid in descendants(proc.pid)}
        time.sleep(a.window)
        after = {pid: sample(pid) for pid in descendants(proc.pid)}
        last_generation = generation(out)
    finally:
        code = proc.wait()
    processes = []
    for pid, end in sorted(after.items()):
        start = before.get(pid)
        if end is None or start is None:
            continue
        threads = []
        for tid, t in end["threads"].items():
            s = start["threads"].get(tid)
            if s is not None:
                threads.append({"name": t["name"], "cores": (t["cpu_s"] - s["cpu_s"]) / a.window,
                                "voluntary_switches_per_s": (t["switches"][0] - s["switches"][0]) / a.window,
                                "involuntary_switches_per_s": (t["switches"][1] - s["switches"][1]) / a.window,
                                "minor_faults_per_s": (t["minor_faults"] - s["minor_faults"]) / a.window})
        threads.sort(key=lambda t: -t["cores"])
        processes.append({"pid": pid, "role": role(end["command"]), "command": portable(end["command"]),
                          "cores": sum(t["cores"] for t in threads),
                          "minor_faults_per_s": sum(t["minor_faults_per_s"] for t in threads), "threads": threads})
    total = sum(p_["cores"] for p_ in processes)
    for p_ in processes:
        print(f"{p_['cores']:5.3f} cores  {p_['role']:<16} pid {p_['pid']}, {p_['minor_faults_per_s']:.0f} minor page "
              "faults a second")
        for t in p_["threads"]:
            if t["cores"] >= 0.003:
                print(f"      {t['cores']:5.3f}  thread {t['name']}")
    print(f"total {total:.2f} cores over {a.window:g} s, generations {first_generation} to {last_generation}; "
          f"the command's exit code {code}")
    write_json(a.json, {"command": portable(" ".join(command)), "window_s": a.window, "generations": [first_generation,
                        last_generation], "total_cores": total, "processes": processes, "exit_code": code})
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
