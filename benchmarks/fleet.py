"""A fleet of evaluator hosts, simulated on one machine: real ROS processes, the real scheduler and MAC, episodes
that are waits.

    python -m benchmarks.fleet --hosts 10 50 --workers-per-host 100 20 --budget paper --generations 3 \
        --json docs/results/bench_fleet.json

Starts Fast DDS's discovery server, each row's ``--hosts`` evaluator nodes (each a process and one DDS participant,
its workers simulated: ``simulated_episode_s``, the measured length of one of the budget's episodes on this machine,
with no Metaworld) and the evolver on the budget's population, episodes and steps (MT10, randomized goals, the
Table I networks), every process a client of the discovery server. ``--hosts`` and ``--workers-per-host`` pair up
(one value of either serves every row). It measures, from the evolver's log and run log, its /proc CPU times and
the evaluators' own records (written as they stop):

- ``join_s``: from an evaluator's start to the evolver's "joined" line for it (the slowest, and the median);
- ``generation_s``: the wall time of a generation after the first, over them all (from generation 0's record to the
  end of the run, over their count; a record's time carries the varying delay of its writing, which a median
  of the intervals between two records does not cancel), and ``generation_s_median`` that median;
- ``utilisation``: the busy worker-seconds over the available ones from generation 0's record to the end of the run
  (the gaps between generations, when the evolver selects and breeds, included). A record is written once the next
  generation's offspring are bred, so the window opens with generation 1 under way: the gap into generation 1 is not
  in it, the later ones are (and ``generation_s``, over the same window, is that much shorter than a generation);
- ``lease_latency_s``: from the end of a generation to the first episode its successor starts on each host
  (median over hosts and generations: the evolver's selection, breeding, decoding, MAC and the leases' delivery);
- ``evolver_cpu_s_per_generation`` (median over the generations after the first; its share per 1,000 workers
  beside it), ``train_s_per_generation`` (the engine's ask and tell, which do not depend on the fleet) and
  ``transport_s_per_generation`` (leases built, signed and sent, results' MACs: by bytes, flat in the fleet);
- ``leases_per_generation`` (messages) and ``lease_bytes_per_generation`` (the parameters delivered);
- ``hosts_cores``: the cores the hosts' processes used together over the generations after the first (their /proc
  CPU times), against the machine's; with ``evolver_cores``, what the simulation itself takes of the cores that the
  evolver and every host's loop share here, and a real fleet's hosts do not;
- liveness: the heartbeats the evolver read a second, the largest gap and the 99th percentile of the gaps between
  two heartbeats of one host as the evolver read them, and as each host sent them (the slowest host), how long a
  heartbeat waited in the evolver to be read (its 99th percentile and largest), the evolver loop's longest turn,
  and ``vanished``: hosts the evolver took for gone (``evaluator_timeout_s``, the setting's
  default unless ``--evaluator-timeout``).

Every process uses Fast DDS's built-in transports: shared memory between the processes of this machine, and UDP.
``--udp`` keeps them on UDPv4 only (``FASTDDS_BUILTIN_TRANSPORTS``), as between hosts that share no memory: a host's
receive is then a copy through the kernel's loopback, and no shared-memory port is shared (on Fast DDS 2.14 a
simulated host once spun its asynchronous writer thread, ``dds.asyn``, while its other DDS threads waited, one on a
shared-memory port's interprocess lock, one on a writer's; it never joined, and took CPU from the rest).

Before each row, ``fastdds shm clean`` removes the shared-memory ports and segments of dead processes (a process
killed mid-send leaves its port's lock held, and a later participant's sends to that port then wait on it: seen as an
evolver wedged in its first publisher for minutes); what it removed is in the row (``shm_clean``).

Rows are appended to an existing ``--json`` file's rows of other sizes (rows measured before leases went out a host
at a time, which lack ``delivery``, are dropped). From the largest row it also prints the wall time of the budget's
whole run on that many workers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amfea_ros.core.tasks import architecture, resolve_tasks
from amfea_ros.envs import EvalSettings, TaskEvaluator
from amfea_ros.experiments import BUDGETS
from amfea_ros.nodes.common import liveness
from amfea_ros.orchestration import auth
from amfea_ros.orchestration.processes import (
    DISCOVERY_SERVER_READY,
    Children,
    discovery_server_command,
    ros_environment,
)
from amfea_ros.policy.mlp import param_count
from amfea_ros.runlog import RunPaths, read_records
from amfea_ros.settings import SPECS

from .common import ROOT, table, write_json

DOMAIN_ID, PORT = 121, 11931
DELIVERY = "per-host"
"""What the rows measure: a host's share of a generation in one lease (rows without it measured a lease of one
task at a time, up to 8 individuals)."""
CLK_TCK = os.sysconf("SC_CLK_TCK")


def transport_name(udp: bool) -> str:
    """A row's transport between the simulated hosts (rows without one used Fast DDS's built-in transports)."""
    return "UDPv4" if udp else "shared memory and UDPv4"


def row_key(row: dict) -> tuple:
    """What a new row replaces in the JSON file: the row of the same size and transport."""
    return (row["budget"], row["hosts"], row["workers_per_host"], row["episodes"],
            row.get("transport", transport_name(False)))


def episode_seconds(steps: int, repeats: int = 2) -> float:
    """The median wall time of one ``steps``-step episode of an MT10 task with its Table I network (random
    weights, no early end), measured here."""
    times = []
    rng = np.random.default_rng(0)
    ev = TaskEvaluator(EvalSettings(steps=steps, episodes=1))
    for task in resolve_tasks("MT10"):
        arch = architecture(task)
        params = rng.uniform(-0.5, 0.5, param_count(arch)).astype(np.float32)
        ev.evaluate(task, arch, params)  # builds the env
        for _ in range(repeats):
            start = time.perf_counter()
            ev.evaluate(task, arch, params)
            times.append(time.perf_counter() - start)
    return float(statistics.median(times))


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def clean_shared_memory() -> str:
    """``fastdds shm clean`` (beside this interpreter): Fast DDS's shared-memory files of dead processes removed, those
    in use kept; its report, or why it did not run."""
    beside = Path(sys.executable).parent / "fastdds"
    binary = str(beside) if beside.exists() else shutil.which("fastdds")  # the venv's, or a ROS install's
    if binary is None:
        return "fastdds not found"
    try:
        done = subprocess.run([binary, "shm", "clean"], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "fastdds shm clean did not end within 120 s"
    return " / ".join(line.strip() for line in done.stdout.splitlines() if line.strip()) or f"exit {done.returncode}"


def cpu_sum(pids: list[int]) -> float:
    """The CPU seconds of the processes of ``pids`` still running."""
    total = 0.0
    for pid in pids:
        try:
            total += cpu_s(pid)
        except (OSError, IndexError, ValueError):
            pass
    return total


def log_times(text: str, pattern: str) -> dict[str, float]:
    """ROS log lines ``[INFO] [epoch] [node]: ... pattern(group id) ...``: the epoch of the first line per id."""
    out = {}
    for line in text.splitlines():
        stamp = re.search(r"\[(\d+\.\d+)\]", line)
        found = re.search(pattern, line)
        if stamp and found and found[1] not in out:
            out[found[1]] = float(stamp[1])
    return out


def per_generation(values: list[float]) -> float | None:
    """The median over the generations after the first (None without any)."""
    return statistics.median(values) if values else None


def clipped(intervals, start: float, end: float) -> float:
    return sum(max(0.0, min(b, end) - max(a, start)) for a, b in intervals)


def run_fleet(hosts: int, workers: int, budget: str, generations: int, episode_s: float, tmp: Path, *,
              episodes: int | None = None, evaluator_timeout_s: float | None = None,
              udp: bool = False) -> dict:
    b = BUDGETS[budget]
    episodes = episodes or b.random_episodes
    timeout = evaluator_timeout_s or SPECS["evaluator_timeout_s"].default
    key = auth.create_key(tmp / "run.key")
    server = f"127.0.0.1:{PORT}"
    env = {**ros_environment(DOMAIN_ID, "LOCALHOST", tmp / "ros_log", discovery_server=server),
           auth.KEY_ENV: str(key)}
    if udp:  # as between hosts: UDP only, no shared-memory port between the simulated hosts
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    else:  # Fast DDS's own choice, as between the processes of one machine: shared memory, and UDP
        env.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    shm_clean = clean_shared_memory()
    procs = Children(env, tmp / "logs")
    out = tmp / "run"
    try:
        cmd, extra = discovery_server_command(server)
        procs.start("discovery_server", cmd, env={**env, **extra})
        deadline = time.monotonic() + 20
        while DISCOVERY_SERVER_READY not in procs.log("discovery_server"):
            if time.monotonic() > deadline:
                raise RuntimeError(f"the discovery server did not start:\n{procs.log('discovery_server')}")
            time.sleep(0.1)
        started, host_pids = {}, []
        for i in range(hosts):
            started[f"host{i}"] = time.time()
            host = procs.start(f"host{i}", [sys.executable, "-m", "amfea_ros.nodes.evaluator", "--ros-args",
                                            "-p", f"evaluator_id:=host{i}", "-p", f"workers:={workers}",
                                            "-p", f"simulated_episode_s:={episode_s!r}",
                                            "-p", f"simulation_log:={tmp / f'host{i}.json'}"], cwd=ROOT)
            host_pids.append(host.pid)
        evolver = procs.start("evolver", [
            sys.executable, "-m", "amfea_ros.nodes.evolver", "--ros-args", "-p", "tasks:=MT10",
            "-p", f"pop_per_task:={b.pop_per_task}", "-p", f"generations:={generations}", "-p", f"steps:={b.steps}",
            "-p", f"episodes:={episodes}", "-p", "goals:=random", "-p", "held_out_episodes:=0",
            "-p", "checkpoint_every:=1000", "-p", f"output_dir:={out}", "-p", "linger_s:=0.5",
            "-p", f"evaluator_timeout_s:={timeout!r}"], cwd=ROOT)
        records_at, cpu_at, hosts_cpu_at = [], [], []
        log = RunPaths(out).log
        while evolver.poll() is None:
            n = len(read_records(log)) if log.exists() else 0
            if n > len(records_at):
                records_at += [time.time()] * (n - len(records_at))
                cpu_at += [cpu_s(evolver.pid)] * (n - len(cpu_at))
                hosts_cpu_at += [cpu_sum(host_pids)] * (n - len(hosts_cpu_at))
            time.sleep(0.05)
        if evolver.returncode != 0:
            raise RuntimeError(f"the evolver failed:\n{procs.log('evolver')[-3000:]}")
        n = len(read_records(log))
        records_at += [time.time()] * (n - len(records_at))
    finally:
        procs.stop(grace_s=20.0)
    evolver_log = procs.log("evolver")
    joined = log_times(evolver_log, r"evaluator (host\d+) joined")
    join_s = [joined[h] - started[h] for h in started if h in joined]
    sims = [json.loads((tmp / f"host{i}.json").read_text()) for i in range(hosts) if (tmp / f"host{i}.json").exists()]
    window = (records_at[0], records_at[-1])  # from the end of generation 0 to the end of the run
    busy = sum(clipped(s["intervals"], *window) for s in sims)
    available = sum(s["workers"] for s in sims) * (window[1] - window[0])
    latencies = []
    for s in sims:
        starts = sorted(a for a, _ in s["intervals"])
        for boundary in records_at[:-1]:
            first = next((a for a in starts if a >= boundary), None)
            if first is not None:
                latencies.append(first - boundary)
    leases = [t for s in sims for t in s["leases"] if window[0] <= t[0] <= window[1]]
    gens_after_first = len(records_at) - 1
    summary = json.loads(RunPaths(out).summary.read_text())
    records = read_records(log)[1:]  # after the first, which carries the joins
    beats = liveness(evolver_log) or {}
    sent = [s["heartbeat_gaps"] for s in sims if "heartbeat_gaps" in s]
    cpu = per_generation(list(np.diff(cpu_at)))
    hosts_cpu = per_generation(list(np.diff(hosts_cpu_at)))
    generation_s = (records_at[-1] - records_at[0]) / gens_after_first if gens_after_first else None
    generation_median = statistics.median(np.diff(records_at)) if gens_after_first else None
    return {
        "delivery": DELIVERY, "transport": transport_name(udp),
        "budget": budget, "hosts": hosts, "hosts_joined": len(joined),
        "workers_per_host": workers, "workers": hosts * workers, "generations": generations, "episodes": episodes,
        "steps": b.steps,
        "individuals_per_generation": 10 * b.pop_per_task, "episode_s": episode_s, "evaluator_timeout_s": timeout,
        "utilisation": busy / available if available else 0.0,
        "join_s": max(join_s) if join_s else None, "join_s_median": statistics.median(join_s) if join_s else None,
        "generation_s": generation_s, "generation_s_median": generation_median,
        "lease_latency_s": statistics.median(latencies) if latencies else None,
        "evolver_cpu_s_per_generation": cpu,
        "evolver_cpu_s_per_generation_per_1000_workers": None if cpu is None else 1000 * cpu / (hosts * workers),
        "hosts_cpu_s_per_generation": hosts_cpu,
        "hosts_cores": None if hosts_cpu is None or not generation_s else hosts_cpu / generation_s,
        "evolver_cores": None if cpu is None or not generation_s else cpu / generation_s,
        "machine_cores": os.cpu_count(), "shm_clean": shm_clean,
        "train_s_per_generation": per_generation([r["train_time"] for r in records]),
        "transport_s_per_generation": per_generation([r["transport_time"] for r in records if "transport_time" in r]),
        "leases_per_generation": len(leases) / gens_after_first if gens_after_first else None,
        "lease_bytes_per_generation": sum(nbytes for _, nbytes in leases) / gens_after_first if gens_after_first
        else None,
        "heartbeats_read_per_s": beats["heartbeats"] / (records_at[-1] - min(started.values())) if beats else None,
        "heartbeat_gap_p99_s": beats.get("gap_p99"), "heartbeat_gap_max_s": beats.get("gap_max"),
        "heartbeat_sent_gap_max_s": max((s["max"] for s in sent), default=None),
        "heartbeat_sent_gap_p99_s": max((s["p99"] for s in sent), default=None),
        "evolver_turn_max_s": beats.get("turn_max"),
        "heartbeat_read_lag_p99_s": beats.get("lag_p99"), "heartbeat_read_lag_max_s": beats.get("lag_max"),
        "vanished": len(re.findall(r"evaluator host\d+ vanished", evolver_log)),
        "reassigned": summary.get("reassigned", 0),
        "evaluations_by_evaluator": len(summary.get("evaluations_by_evaluator", {})),
        "evaluations": sum(summary.get("evaluations_by_evaluator", {}).values()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hosts", type=int, nargs="+", default=[50])
    p.add_argument("--workers-per-host", type=int, nargs="+", default=[20],
                   help="one value per --hosts value, or one for all")
    p.add_argument("--budget", choices=["paper", "demo"], default="paper")
    p.add_argument("--episodes", type=int, default=0, help="episodes per evaluation (0: the budget's)")
    p.add_argument("--evaluator-timeout", type=float, default=0.0,
                   help="the evolver's evaluator_timeout_s (0: the setting's default)")
    p.add_argument("--episode-s", type=float, default=0.0,
                   help="the simulated episode's length in seconds (0: the time one of the budget's episodes takes "
                   "here, measured at the start; a fixed one compares two checkouts side by side)")
    p.add_argument("--generations", type=int, default=3, help="generations of the run (the first is left out of "
                   "the per-generation figures: it carries the joins)")
    p.add_argument("--json", default="")
    p.add_argument("--keep-logs", default="", help="a folder to keep each row's logs and records in")
    p.add_argument("--udp", action="store_true",
                   help="every process on UDPv4 only, as between hosts that share no memory (default: Fast DDS's "
                   "built-in transports, shared memory between the processes of this machine, and UDP)")
    a = p.parse_args(argv)
    # a SIGTERM (a timeout, a scheduler) unwinds like Ctrl-C, so every process started below is stopped by its PID
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    per_host = a.workers_per_host * len(a.hosts) if len(a.workers_per_host) == 1 else a.workers_per_host
    if len(per_host) != len(a.hosts):
        p.error(f"{len(a.workers_per_host)} --workers-per-host values for {len(a.hosts)} --hosts values")
    steps = BUDGETS[a.budget].steps
    if a.episode_s < 0:
        p.error(f"--episode-s must be 0 or more, got {a.episode_s}")
    episode_s = a.episode_s or episode_seconds(steps)
    print(f"one {steps}-step episode: {episode_s * 1000:.1f} ms"
          + (" (given)" if a.episode_s else " (measured here, the median over MT10's tasks)"), flush=True)
    rows = []
    for hosts, workers in zip(a.hosts, per_host):
        with tempfile.TemporaryDirectory(prefix="amfea_fleet_") as tmp:
            try:
                row = run_fleet(hosts, workers, a.budget, a.generations, episode_s, Path(tmp), episodes=a.episodes,
                                evaluator_timeout_s=a.evaluator_timeout, udp=a.udp)
            finally:
                if a.keep_logs:  # every process's log, the evolver's run log and the hosts' records
                    shutil.copytree(tmp, Path(a.keep_logs) / f"hosts{hosts}_workers{workers}", dirs_exist_ok=True)
        row["command"] = (f"python -m benchmarks.fleet --hosts {hosts} --workers-per-host {workers} "
                          f"--budget {a.budget} --generations {a.generations}"
                          + (f" --episodes {a.episodes}" if a.episodes else "")
                          + (f" --episode-s {a.episode_s:g}" if a.episode_s else "")
                          + (f" --evaluator-timeout {a.evaluator_timeout:g}" if a.evaluator_timeout else "")
                          + (" --udp" if a.udp else ""))
        row["loadavg_after"] = os.getloadavg()
        rows.append(row)
        print(json.dumps(row), flush=True)
    headers = ["hosts", "joined", "workers", "utilisation", "join s (max)", "generation s", "lease latency s",
               "evolver CPU s / gen", "per 1,000 workers", "hosts' cores", "leases / gen", "MB / gen", "beat gap p99 s",
               "beat gap max s", "vanished"]
    print(table(headers, [[r["hosts"], r["hosts_joined"], r["workers"], r["utilisation"], r["join_s"],
                           r["generation_s"], r["lease_latency_s"], r["evolver_cpu_s_per_generation"],
                           r["evolver_cpu_s_per_generation_per_1000_workers"], r["hosts_cores"],
                           r["leases_per_generation"],
                           (r["lease_bytes_per_generation"] or 0) / 1e6, r["heartbeat_gap_p99_s"],
                           r["heartbeat_gap_max_s"], r["vanished"]] for r in rows]))
    big = max(rows, key=lambda r: r["workers"])
    if big["generation_s"]:
        total = BUDGETS[a.budget].generations * big["generation_s"]
        print(f"the {a.budget} budget's {BUDGETS[a.budget].generations} generations on {big['workers']} workers: "
              f"{total / 3600:.2f} h at {big['generation_s']:.1f} s a generation")
    if a.json:
        path = Path(a.json)
        old = json.loads(path.read_text()).get("rows", []) if path.exists() else []
        fresh = {row_key(n) for n in rows}
        keep = [r for r in old if r.get("delivery") == DELIVERY and row_key(r) not in fresh]
        write_json(a.json, {"rows": sorted(keep + rows, key=lambda r: (r["budget"], r["workers"], r["hosts"]))})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
