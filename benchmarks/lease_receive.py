"""What receiving a lease costs a node, with its freed heap memory handed back to the kernel (glibc's default) and
kept for the next message (``amfea_ros.transport.heap.retain_freed_memory``, which every node calls at start).

    python -m benchmarks.lease_receive --json docs/results/bench_lease_receive.json

Two processes on their own domain with the suite's Fast DDS profile: one publishes ``--messages`` GenotypeBatch
messages of each ``--mb`` size (a lease's parameters) with the evolver's work QoS, 50 ms apart, one takes them as an
evaluator does. Measured in the subscriber from its ``--warmup``-th message on: its CPU (every thread: Fast DDS's
receive threads, the take, and whatever the process does between messages) and its minor page faults, per message;
and its peak resident memory over its whole life. In the publisher: the CPU of each publish call. The two settings
alternate over ``--repeats`` rounds; the medians are reported.
"""

from __future__ import annotations

import argparse
import array
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

from .common import ROOT, median, table, write_json

ROLE_TIMEOUT_S = 60.0
"""The longest either side waits: for its match, for its messages, for their acknowledgement."""


def _usage() -> tuple[float, int, int]:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime, u.ru_minflt, u.ru_maxrss


def role(name: str, retain: bool, count: int, mb: float, warmup: int) -> dict:
    """One side, in a process of its own; its measurements (the subscriber's from message ``warmup`` on)."""
    from amfea_ros.transport.heap import retain_freed_memory

    retained = retain_freed_memory() if retain else False
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    from amfea_ros.transport import qos
    from amfea_ros.transport.messages import import_messages

    msg_types, _ = import_messages()
    rclpy.init()
    node = rclpy.create_node(f"lease_{name}")
    deadline = time.monotonic() + ROLE_TIMEOUT_S
    try:
        if name == "sub":
            marks: list[tuple[float, int]] = []
            node.create_subscription(msg_types.GenotypeBatch, "leases", lambda m: marks.append(_usage()[:2]),
                                     qos.WORK)
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while len(marks) < count and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.5)
            if len(marks) < count:
                raise RuntimeError(f"received {len(marks)} of {count} messages")
            (cpu0, faults0), (cpu1, faults1) = marks[warmup - 1], marks[-1]
            n = count - warmup
            return {"retained": retained, "cpu_ms_per_message": 1e3 * (cpu1 - cpu0) / n,
                    "faults_per_message": (faults1 - faults0) / n, "max_rss_mb": _usage()[2] / 1024}
        publisher = node.create_publisher(msg_types.GenotypeBatch, "leases", qos.WORK)
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no subscriber matched within {ROLE_TIMEOUT_S:g} s")
            time.sleep(0.05)
        msg = msg_types.GenotypeBatch()
        msg.parameters = array.array("f", bytes(int(mb * 1e6) // 4 * 4))
        cpu = []
        for _ in range(count):
            before = time.process_time()
            publisher.publish(msg)
            cpu.append(1e3 * (time.process_time() - before))
            time.sleep(0.05)  # the subscriber takes each before the next (as an evaluator between leases)
        if not publisher.wait_for_all_acked(Duration(seconds=ROLE_TIMEOUT_S)):  # reliable: all in before it goes
            raise RuntimeError(f"the messages were not all acknowledged within {ROLE_TIMEOUT_S:g} s")
        return {"retained": retained, "publish_cpu_ms": median(cpu)}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def measure(retain: bool, count: int, mb: float, warmup: int, domain: int, tmp: str) -> dict:
    """One run of both sides (each a process of its own, on ``domain``); the subscriber's and the publisher's
    measurements together."""
    if count <= warmup:
        raise ValueError(f"--messages ({count}) must exceed --warmup ({warmup})")
    from amfea_ros.orchestration.processes import ros_environment

    env = ros_environment(domain, "LOCALHOST", tmp)  # the suite's profile unless the environment names one
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    out = {}
    cmd = [sys.executable, "-m", "benchmarks.lease_receive", "--retain", str(int(retain)), "--messages", str(count),
           "--mb", str(mb), "--warmup", str(warmup), "--role"]
    with open(os.path.join(tmp, "sub.json"), "w") as sub_out:
        sub = subprocess.Popen([*cmd, "sub"], env=env, cwd=ROOT, stdout=sub_out)
        try:
            pub = subprocess.run([*cmd, "pub"], env=env, cwd=ROOT, capture_output=True, text=True,
                                 timeout=3 * ROLE_TIMEOUT_S)
            if pub.returncode != 0:
                raise RuntimeError(f"the publisher exited {pub.returncode}: {pub.stderr[-2000:]}")
            sub.wait(timeout=2 * ROLE_TIMEOUT_S)
        finally:
            if sub.poll() is None:
                sub.kill()
                sub.wait()
    if sub.returncode != 0:
        raise RuntimeError(f"the subscriber exited {sub.returncode}")
    with open(os.path.join(tmp, "sub.json")) as f:
        out.update(json.loads(f.read().strip().splitlines()[-1]))
    out.update(json.loads(pub.stdout.strip().splitlines()[-1]))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mb", type=float, nargs="+", default=[3.4, 6.5],
                   help="message sizes in MB (6.5: the mean lease of the fleet benchmark's 10-host row, 357 MB in 55 "
                        "leases)")
    p.add_argument("--messages", type=int, default=40)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--domain-id", type=int, default=136)
    p.add_argument("--json", default="")
    p.add_argument("--role", choices=["sub", "pub"], help=argparse.SUPPRESS)
    p.add_argument("--retain", type=int, default=1, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.role:
        print(json.dumps(role(a.role, bool(a.retain), a.messages, a.mb[0], a.warmup)), flush=True)
        return 0
    runs: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="amfea_lease_") as tmp:
        for _ in range(a.repeats):
            for mb in a.mb:
                for retain in (False, True):
                    runs.setdefault(f"{mb:g} {int(retain)}", []).append(
                        measure(retain, a.messages, mb, a.warmup, a.domain_id, tmp))
    keys = ("cpu_ms_per_message", "faults_per_message", "max_rss_mb", "publish_cpu_ms")
    rows = []
    for mb in a.mb:
        for retain in (False, True):
            got = runs[f"{mb:g} {int(retain)}"]
            rows.append({"mb": mb, "retain": retain, "retained": all(r["retained"] for r in got) if retain else False,
                         **{k: median([r[k] for r in got]) for k in keys}})
    print(table(["MB", "freed memory", "subscriber CPU ms per message", "minor faults per message",
                 "subscriber peak RSS MB", "publish CPU ms"],
                [(r["mb"], "kept" if r["retain"] else "handed back", r["cpu_ms_per_message"],
                  r["faults_per_message"], r["max_rss_mb"], r["publish_cpu_ms"]) for r in rows]))
    write_json(a.json, {"messages": a.messages, "warmup": a.warmup, "repeats": a.repeats, "rows": rows,
                        "runs": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
