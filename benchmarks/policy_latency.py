"""e) Policy server: observation -> action over topics (and over the GetAction service), p50 / p99.

The policy server runs as its own process with a reach-v3 policy of the Table I architecture (random weights, as
the evolver would publish it on /amfea/best_policy). A client process publishes one 39-value observation at a time
on /amfea/policy/reach_v3/observation and waits for the action on .../action before sending the next, so each
sample is one full round trip through two DDS hops and the policy MLP. The same is then done through
/amfea/get_action.

    python -m benchmarks.policy_latency --json docs/results/bench_policy_latency.json   # 2000 round trips, 500 calls
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amfea_ros.orchestration.processes import Children, ros_environment

from .common import ROOT, machine, table, write_json

TASK = "reach-v3"


def client(samples: int, calls: int, result: str) -> int:
    import rclpy
    from std_msgs.msg import Float32MultiArray, String

    from amfea_ros.core import UnifiedSpace, architecture
    from amfea_ros.transport import qos
    from amfea_ros.transport.convert import to_field
    from amfea_ros.transport.messages import import_messages

    msgs, srvs = import_messages()
    rclpy.init()
    node = rclpy.create_node("bench_policy_client")
    tasks = node.create_publisher(String, "/amfea/tasks", qos.LATCHED)
    best = node.create_publisher(msgs.BestPolicy, "/amfea/best_policy", qos.LATCHED)
    obs_pub = node.create_publisher(Float32MultiArray, "/amfea/policy/reach_v3/observation", qos.STREAM)
    actions: list[float] = []
    node.create_subscription(Float32MultiArray, "/amfea/policy/reach_v3/action",
                             lambda m: actions.append(time.perf_counter()), qos.STREAM)
    cli = node.create_client(srvs.GetAction, "/amfea/get_action")
    tasks.publish(String(data=TASK))
    arch = architecture(TASK)
    space = UnifiedSpace([arch])
    msg = msgs.BestPolicy()
    msg.task_index, msg.task, msg.activation, msg.generation = 0, TASK, "tanh", 1
    msg.architecture = to_field(arch, np.uint32)
    msg.parameters = to_field(space.decode_flat(np.random.default_rng(0).uniform(0.3, 0.7, space.dim), 0),
                              np.float32)
    best.publish(msg)
    obs = np.random.default_rng(1).uniform(-1, 1, (samples, 39)).astype(np.float32)

    def round_trip(i: int, timeout: float = 5.0) -> float:
        n = len(actions)
        out = Float32MultiArray()
        out.data = to_field(obs[i % len(obs)], np.float32)
        start = time.perf_counter()
        obs_pub.publish(out)
        deadline = start + timeout
        while len(actions) == n and time.perf_counter() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
        return actions[-1] - start if len(actions) > n else float("nan")

    deadline = time.monotonic() + 60  # until the server has the policy and both stream ends are matched
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if obs_pub.get_subscription_count() and node.count_publishers("/amfea/policy/reach_v3/action"):
            if not np.isnan(round_trip(0, timeout=0.5)):
                break
    else:
        raise SystemExit("the policy server never answered")
    for i in range(50):  # warm-up
        round_trip(i)
    topic = [round_trip(i) for i in range(samples)]
    if not cli.wait_for_service(timeout_sec=30):
        raise SystemExit("/amfea/get_action not available")
    service = []
    for i in range(calls):
        req = srvs.GetAction.Request()
        req.task, req.observation = TASK, to_field(obs[i % len(obs)], np.float32)
        start = time.perf_counter()
        future = cli.call_async(req)
        rclpy.spin_until_future_complete(node, future, timeout_sec=5)
        service.append(time.perf_counter() - start if future.done() and future.result().ok else float("nan"))
    Path(result).write_text(json.dumps({"topic": topic, "service": service}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--role", choices=["main", "client"], default="main")
    p.add_argument("--samples", type=int, default=2000)
    p.add_argument("--calls", type=int, default=500)
    p.add_argument("--result", default="")
    p.add_argument("--domain-id", type=int, default=89)
    p.add_argument("--json", default="", help="also write the measurements to this JSON file")
    a = p.parse_args(argv)
    if a.role == "client":
        return client(a.samples, a.calls, a.result)
    with tempfile.TemporaryDirectory(prefix="amfea_bench_") as tmp:
        kids = Children(ros_environment(a.domain_id, "LOCALHOST", Path(tmp) / "ros_log"), Path(tmp) / "logs")
        result = Path(tmp) / "latency.json"
        try:
            kids.start("policy_server", [sys.executable, "-m", "amfea_ros.nodes.policy_server"])
            c = kids.start("client", [sys.executable, "-m", "benchmarks.policy_latency", "--role", "client",
                                      "--samples", str(a.samples), "--calls", str(a.calls), "--result", str(result)],
                           cwd=ROOT)
            c.wait(timeout=600)
            if c.returncode != 0:
                raise SystemExit(f"client failed:\n{kids.log('client')[-3000:]}")
            data = json.loads(result.read_text())
        finally:
            kids.stop()
    rows = []
    for name, values in (("topics (observation -> action)", data["topic"]), ("service /amfea/get_action",
                                                                             data["service"])):
        v = np.array(values) * 1e3
        lost = int(np.isnan(v).sum())
        v = v[~np.isnan(v)]
        rows.append((name, len(v), float(np.percentile(v, 50)), float(np.percentile(v, 99)), float(v.max()), lost))
    print(f"machine: {machine()}")
    print(table(["path", "samples", "p50 ms", "p99 ms", "max ms", "lost"], rows))
    print("\ntarget: topic p99 <= 2 ms")
    keys = ("path", "samples", "p50_ms", "p99_ms", "max_ms", "lost")
    write_json(a.json, {"task": TASK, "rows": [dict(zip(keys, row)) for row in rows]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
