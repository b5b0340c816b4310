"""d) Delivering one MT10 generation of genotypes to N evaluators over ROS: bytes and seconds, flat in N.

One generation at Table II's size: P_k = 60 individuals for each MT10 task, decoded to that task's Table I network
(float32), packed eight per ``GenotypeBatch`` (as the evolver's leases of one task were before a host's share went
in one lease: the bytes are the same), published on the evolver's QoS (reliable, keep-all) to N subscriber processes
(the evaluators), the leases dealt round-robin. Two designs side by side:

- ``per-evaluator topic`` (the suite's: amfea/evaluators/<id>/<instance>/leases): each lease goes only to its
  evaluator;
- ``one shared topic`` (the suite's former design): every evaluator receives every lease and drops the others'.

Bytes are counted where they arrive (the parameters of every message each subscriber receives). Timed from the first
message built to the last one received by the last subscriber (one clock: same host), including the array ->
message conversion.

    python -m benchmarks.genotype_delivery                     # N = 1, 2, 4; 5 rounds each; default transports
    python -m benchmarks.genotype_delivery --shm               # also with the package's large SHM profile
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amfea_ros.core import MT10, architecture
from amfea_ros.orchestration.processes import Children, ros_environment
from amfea_ros.policy.mlp import param_count
from amfea_ros.settings import add_setting_flags

from .common import ROOT, machine, median, table, write_json

LEASE = 8


def generation_batches(pop_per_task: int) -> list[tuple[str, tuple[int, ...], int]]:
    out = []
    for task in MT10:
        arch = architecture(task)
        for start in range(0, pop_per_task, LEASE):
            out.append((task, arch, min(LEASE, pop_per_task - start)))
    return out


def _init_ros():
    import rclpy

    rclpy.init()
    return rclpy


def subscriber(index: int, shared: bool) -> int:
    rclpy = _init_ros()
    from std_msgs.msg import String

    from amfea_ros.transport import qos
    from amfea_ros.transport.messages import import_messages
    from amfea_ros.transport.names import work_topic

    msgs, _ = import_messages()
    node = rclpy.create_node(f"bench_evaluator_{index}")
    ack = node.create_publisher(String, "/bench/ack", qos.WORK)
    counts: dict[int, int] = {}
    floats: dict[int, int] = {}

    def on_batch(msg):
        counts[msg.generation] = counts.get(msg.generation, 0) + 1
        floats[msg.generation] = floats.get(msg.generation, 0) + len(msg.parameters)
        if counts[msg.generation] == int(msg.seed):  # the publisher puts the count this subscriber gets here
            ack.publish(String(data=json.dumps({"index": index, "round": msg.generation, "t": time.time(),
                                                "floats": floats[msg.generation]})))

    topic = "/bench/genotypes" if shared else "/bench/" + work_topic(f"e{index}", f"i{index:016x}")
    node.create_subscription(msgs.GenotypeBatch, topic, on_batch, qos.WORK)
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def publisher(subscribers: int, shared: bool, rounds: int, pop_per_task: int, result: str) -> int:
    rclpy = _init_ros()
    from std_msgs.msg import String

    from amfea_ros.transport import qos
    from amfea_ros.transport.convert import to_field
    from amfea_ros.transport.messages import import_messages, set_groups
    from amfea_ros.transport.names import work_topic

    msgs, _ = import_messages()
    node = rclpy.create_node("bench_evolver")
    if shared:
        pubs = [node.create_publisher(msgs.GenotypeBatch, "/bench/genotypes", qos.WORK)] * subscribers
    else:
        pubs = [node.create_publisher(msgs.GenotypeBatch, "/bench/" + work_topic(f"e{i}", f"i{i:016x}"), qos.WORK)
                for i in range(subscribers)]
    acks: list[dict] = []
    node.create_subscription(String, "/bench/ack", lambda m: acks.append(json.loads(m.data)), qos.WORK)
    deadline = time.monotonic() + 60
    wanted = subscribers if shared else 1
    while (any(p.get_subscription_count() < wanted for p in pubs)
           or node.count_publishers("/bench/ack") < subscribers):
        rclpy.spin_once(node, timeout_sec=0.1)
        if time.monotonic() > deadline:
            raise SystemExit("subscribers did not match within 60 s")
    batches = generation_batches(pop_per_task)
    rng = np.random.default_rng(0)
    params = {task: rng.uniform(-1, 1, (LEASE, param_count(arch))).astype(np.float32)
              for task, arch, _ in batches}
    total_floats = sum(n * param_count(arch) for _, arch, n in batches)
    share = [len(range(i, len(batches), subscribers)) for i in range(subscribers)]  # leases dealt round-robin
    times = []
    for rnd in range(rounds):
        acks.clear()
        start = time.time()
        for lease, (task, arch, n) in enumerate(batches):
            msg = msgs.GenotypeBatch()
            msg.generation, msg.lease_id = rnd, lease
            msg.seed = len(batches) if shared else share[lease % subscribers]
            set_groups(msg, [MT10.index(task)], [task], [n], [arch])
            msg.individual_ids = to_field(np.arange(n), np.uint64)
            msg.parameters = to_field(params[task][:n], np.float32)
            pubs[lease % subscribers].publish(msg)
        published = time.time() - start
        deadline = time.monotonic() + 120
        while len([a for a in acks if a["round"] == rnd]) < subscribers:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise SystemExit(f"round {rnd}: only {len(acks)} of {subscribers} subscribers got everything")
        mine = [a for a in acks if a["round"] == rnd]
        times.append({"published": published, "delivered": max(a["t"] for a in mine) - start,
                      "received_floats": sum(a["floats"] for a in mine)})
    Path(result).write_text(json.dumps({"times": times, "messages": len(batches), "floats": total_floats}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_config(shm: bool, shared: bool, subscribers: int, rounds: int, pop_per_task: int, domain: int,
               tmp: Path) -> dict:
    env = ros_environment(domain, "LOCALHOST", tmp / "ros_log", shm=shm)
    name = f"{'shm' if shm else 'default'}_{'shared' if shared else 'own'}_{subscribers}"
    kids = Children(env, tmp / f"logs_{name}")
    me = [sys.executable, "-m", "benchmarks.genotype_delivery"] + (["--shared"] if shared else [])
    result = tmp / f"result_{name}.json"
    try:
        for i in range(subscribers):
            kids.start(f"subscriber_{i}", me + ["--role", "subscriber", "--index", str(i)], cwd=ROOT)
        pub = kids.start("publisher", me + ["--role", "publisher", "--subscribers", str(subscribers), "--rounds",
                                            str(rounds), "--pop-per-task", str(pop_per_task), "--result",
                                            str(result)], cwd=ROOT)
        pub.wait(timeout=600)
        if pub.returncode != 0 or not result.exists():
            raise SystemExit(f"publisher failed:\n{kids.log('publisher')[-3000:]}")
        return json.loads(result.read_text())
    finally:
        kids.stop()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--role", choices=["main", "publisher", "subscriber"], default="main")
    p.add_argument("--index", type=int, default=0)
    p.add_argument("--subscribers", type=int, default=2)
    p.add_argument("--evaluators", type=int, nargs="+", default=[1, 2, 4], help="values of N to measure")
    p.add_argument("--shared", action="store_true", help="(internal) the one-shared-topic design")
    p.add_argument("--shm", action="store_true", help="also measure with the package's large SHM profile")
    p.add_argument("--rounds", type=int, default=5)
    add_setting_flags(p, {"pop_per_task": 60})
    p.add_argument("--result", default="")
    p.add_argument("--json", default="", help="also write the rows to this JSON file")
    p.add_argument("--domain-id", type=int, default=88)
    a = p.parse_args(argv)
    if a.role == "subscriber":
        return subscriber(a.index, a.shared)
    if a.role == "publisher":
        return publisher(a.subscribers, a.shared, a.rounds, a.pop_per_task, a.result)
    rows, records = [], []
    with tempfile.TemporaryDirectory(prefix="amfea_bench_") as tmp:
        for shm in (False, True) if a.shm else (False,):
            for shared in (False, True):
                for n in a.evaluators:
                    r = run_config(shm, shared, n, a.rounds, a.pop_per_task, a.domain_id, Path(tmp))
                    delivered = [t["delivered"] for t in r["times"]]
                    received_mb = median([t["received_floats"] for t in r["times"]]) * 4 / 1e6
                    design = "one shared topic" if shared else "per-evaluator topic"
                    transport = "SHM profile" if shm else "default transports"
                    records.append({"design": design, "transport": transport, "evaluators": n,
                                    "messages": r["messages"], "generation_mb": r["floats"] * 4 / 1e6,
                                    "received_mb": received_mb, "delivered_s": median(delivered),
                                    "delivered_all_s": delivered})
                    rows.append((design, transport, n, r["messages"], round(r["floats"] * 4 / 1e6, 1),
                                 round(received_mb, 1), median(delivered)))
                    print(f"{design}, {transport}, N={n}: delivered in {', '.join(f'{d:.3f}' for d in delivered)} s",
                          flush=True)
        leaks = [f for f in os.listdir("/dev/shm") if f.startswith("fastrtps_") and "port" not in f] \
            if os.path.isdir("/dev/shm") else []
    print()
    print(f"machine: {machine()}; MT10 generation = {len(MT10)} tasks x {a.pop_per_task} individuals; "
          f"median of {a.rounds} rounds")
    print(table(["design", "transport", "evaluators", "messages", "MB per generation", "MB received (all)",
                 "delivered s"], rows))
    for design in ("per-evaluator topic", "one shared topic"):
        mine = [r for r in records if r["design"] == design and r["transport"] == "default transports"]
        if len(mine) > 1:
            first, last = mine[0], mine[-1]
            print(f"{design}: N={last['evaluators']} vs N={first['evaluators']}: bytes received "
                  f"{last['received_mb'] / first['received_mb']:.2f}x, delivery time "
                  f"{last['delivered_s'] / first['delivered_s']:.2f}x")
    print(f"\nfastrtps_* segments left in /dev/shm afterwards: {len(leaks)}")
    write_json(a.json, {"pop_per_task": a.pop_per_task, "rounds": a.rounds, "rows": records})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
