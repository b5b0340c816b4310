"""d) Delivering one MT10 generation of genotypes to the evaluators over ROS.

One generation at Table II's size: P_k = 60 individuals for each MT10 task, decoded to that task's Table I network
(float32), packed eight per ``GenotypeBatch`` as the evolver's leases are, published on the evolver's QoS (reliable,
keep-all) to N subscriber processes (the evaluators). Timed from the first message built to the last one received
by the last subscriber (one clock: same host), including the array -> message conversion. Every evaluator
subscribes to the one genotype topic, so each receives the whole generation. Run with the default Fast DDS
transports and with the package's large shared-memory profile (bringup --shm), side by side.

    python benchmarks/genotype_delivery.py                  # 2 evaluators, 5 rounds each, default and SHM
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

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
from common import machine, median, table  # noqa: E402

from amfea_ros.core import MT10, architecture  # noqa: E402
from amfea_ros.policy.mlp import param_count  # noqa: E402
from amfea_ros.processes import Children, ros_environment  # noqa: E402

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


def subscriber(index: int) -> int:
    rclpy = _init_ros()
    from std_msgs.msg import String

    from amfea_ros.transport import qos
    from amfea_ros.transport.messages import import_messages

    msgs, _ = import_messages()
    node = rclpy.create_node(f"bench_evaluator_{index}")
    ack = node.create_publisher(String, "/bench/ack", qos.WORK)
    counts: dict[int, int] = {}
    expected: dict[int, int] = {}

    def on_batch(msg):
        counts[msg.generation] = counts.get(msg.generation, 0) + 1
        expected[msg.generation] = int(msg.seed)  # the publisher puts the round's message count here
        if counts[msg.generation] == expected[msg.generation]:
            ack.publish(String(data=json.dumps({"index": index, "round": msg.generation, "t": time.time(),
                                                "floats": len(msg.parameters)})))

    node.create_subscription(msgs.GenotypeBatch, "/bench/genotypes", on_batch, qos.WORK)
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def publisher(subscribers: int, rounds: int, pop_per_task: int, result: str) -> int:
    rclpy = _init_ros()
    from std_msgs.msg import String

    from amfea_ros.transport import qos
    from amfea_ros.transport.convert import to_field
    from amfea_ros.transport.messages import import_messages

    msgs, _ = import_messages()
    node = rclpy.create_node("bench_evolver")
    pub = node.create_publisher(msgs.GenotypeBatch, "/bench/genotypes", qos.WORK)
    acks: list[dict] = []
    node.create_subscription(String, "/bench/ack", lambda m: acks.append(json.loads(m.data)), qos.WORK)
    deadline = time.monotonic() + 60
    while (pub.get_subscription_count() < subscribers or node.count_publishers("/bench/ack") < subscribers):
        rclpy.spin_once(node, timeout_sec=0.1)
        if time.monotonic() > deadline:
            raise SystemExit("subscribers did not match within 60 s")
    batches = generation_batches(pop_per_task)
    rng = np.random.default_rng(0)
    params = {task: rng.uniform(-1, 1, (LEASE, param_count(arch))).astype(np.float32)
              for task, arch, _ in batches}
    total_floats = sum(n * param_count(arch) for _, arch, n in batches)
    times = []
    for rnd in range(rounds):
        acks.clear()
        start = time.time()
        for lease, (task, arch, n) in enumerate(batches):
            msg = msgs.GenotypeBatch()
            msg.generation, msg.lease_id, msg.task, msg.seed = rnd, lease, task, len(batches)
            msg.architecture = to_field(arch, np.uint32)
            msg.individual_ids = to_field(np.arange(n), np.uint64)
            msg.parameters = to_field(params[task][:n], np.float32)
            pub.publish(msg)
        published = time.time() - start
        deadline = time.monotonic() + 120
        while len([a for a in acks if a["round"] == rnd]) < subscribers:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise SystemExit(f"round {rnd}: only {len(acks)} of {subscribers} subscribers got everything")
        times.append({"published": published, "delivered": max(a["t"] for a in acks if a["round"] == rnd) - start})
    Path(result).write_text(json.dumps({"times": times, "messages": len(batches), "floats": total_floats}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_config(shm: bool, subscribers: int, rounds: int, pop_per_task: int, domain: int, tmp: Path) -> dict:
    env = ros_environment(domain, "LOCALHOST", tmp / "ros_log", shm=shm)
    kids = Children(env, tmp / ("logs_shm" if shm else "logs_default"))
    me = [sys.executable, str(Path(__file__).resolve())]
    result = tmp / f"result_{int(shm)}.json"
    try:
        for i in range(subscribers):
            kids.start(f"subscriber_{i}", me + ["--role", "subscriber", "--index", str(i)])
        pub = kids.start("publisher", me + ["--role", "publisher", "--subscribers", str(subscribers), "--rounds",
                                            str(rounds), "--pop-per-task", str(pop_per_task), "--result",
                                            str(result)])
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
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--pop-per-task", type=int, default=60)
    p.add_argument("--result", default="")
    p.add_argument("--domain-id", type=int, default=88)
    a = p.parse_args(argv)
    if a.role == "subscriber":
        return subscriber(a.index)
    if a.role == "publisher":
        return publisher(a.subscribers, a.rounds, a.pop_per_task, a.result)
    rows = []
    with tempfile.TemporaryDirectory(prefix="amfea_bench_") as tmp:
        for shm in (False, True):
            r = run_config(shm, a.subscribers, a.rounds, a.pop_per_task, a.domain_id, Path(tmp))
            delivered = [t["delivered"] for t in r["times"]]
            published = [t["published"] for t in r["times"]]
            mb = r["floats"] * 4 / 1e6
            rows.append(("SHM profile" if shm else "default transports", r["messages"], round(mb, 1),
                         a.subscribers, median(published), median(delivered), mb * a.subscribers / median(delivered)))
            print(f"{rows[-1][0]}: delivered in {', '.join(f'{d:.3f}' for d in delivered)} s", flush=True)
        leaks = [f for f in os.listdir("/dev/shm") if f.startswith("fastrtps_")] if os.path.isdir("/dev/shm") else []
    print()
    print(f"machine: {machine()}; MT10 generation = {len(MT10)} tasks x {a.pop_per_task} individuals; "
          f"median of {a.rounds} rounds")
    print(table(["transport", "messages", "MB per generation", "evaluators", "publish s", "delivered s",
                 "MB/s received (all evaluators)"], rows))
    print(f"\ntarget: delivered <= 0.5 s; fastrtps_* files left in /dev/shm afterwards: {len(leaks)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
