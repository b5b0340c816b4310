"""A stand-alone rclpy process used by the tests as an independent subscriber / publisher.

    python tests/ros_probe.py listen OUT_DIR K TIMEOUT     # /amfea/rmp, /amfea/tasks, every task's /amfea/best_policy
    python tests/ros_probe.py serve POLICY.npz TIMEOUT       # latch one best policy (task 0) + /amfea/tasks
    python tests/ros_probe.py arm OUT.json TIMEOUT           # wait for /amfea/arm/episode_success
"""

import json
import sys
import time

import numpy as np
import rclpy
from std_msgs.msg import Bool, Float32MultiArray, String

from amfea_ros.transport import qos
from amfea_ros.transport.convert import from_field, to_field
from amfea_ros.transport.messages import import_messages

msgs, _ = import_messages()


def listen(out_dir, k, timeout):
    node = rclpy.create_node("probe_listen")
    got = {"rmp": None, "tasks": None, "best": {}}

    def on_rmp(m):
        got["rmp"] = {"dims": [(d.label, d.size, d.stride) for d in m.layout.dim],
                      "data": from_field(m.data, np.float32).tolist()}

    def on_best(m):
        got["best"][m.task_index] = m
    node.create_subscription(Float32MultiArray, "/amfea/rmp", on_rmp, qos.LATCHED)
    node.create_subscription(String, "/amfea/tasks", lambda m: got.__setitem__("tasks", m.data), qos.LATCHED)
    node.create_subscription(msgs.BestPolicy, "/amfea/best_policy", on_best, qos.LATCHED_MANY)
    print("ready", flush=True)  # the test starts the graph only after this
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        if got["rmp"] and got["tasks"] and len(got["best"]) == k and all(
                m.generation > 0 for m in got["best"].values()):
            break
    bests = {}
    for idx, m in got["best"].items():
        np.savez(f"{out_dir}/best_{idx}.npz", params=from_field(m.parameters, np.float32),
                 architecture=from_field(m.architecture, np.uint32))
        bests[idx] = {"task": m.task, "fitness": m.fitness, "success": m.success, "generation": m.generation,
                      "activation": m.activation}
    with open(f"{out_dir}/probe.json", "w") as f:
        json.dump({"rmp": got["rmp"], "tasks": got["tasks"], "best": bests}, f)


def serve(policy_path, timeout):
    node = rclpy.create_node("probe_serve")
    data = np.load(policy_path)
    tasks = node.create_publisher(String, "/amfea/tasks", qos.LATCHED)
    best = node.create_publisher(msgs.BestPolicy, "/amfea/best_policy", qos.LATCHED)
    tasks.publish(String(data=str(data["task"])))
    m = msgs.BestPolicy()
    m.task_index, m.task, m.activation = 0, str(data["task"]), str(data["activation"])
    m.architecture = to_field(data["architecture"], np.uint32)
    m.parameters = to_field(data["params"], np.float32)
    m.fitness, m.success, m.generation = float(data["fitness"]), float(data["success"]), int(data["generation"])
    best.publish(m)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)


def arm(out_path, timeout):
    node = rclpy.create_node("probe_arm")
    got = []
    node.create_subscription(Bool, "/amfea/arm/episode_success", lambda m: got.append(m.data), qos.LATCHED)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    with open(out_path, "w") as f:
        json.dump({"success": got}, f)


if __name__ == "__main__":
    rclpy.init()
    mode, *args = sys.argv[1:]
    try:
        if mode == "listen":
            listen(args[0], int(args[1]), float(args[2]))
        elif mode == "serve":
            serve(args[0], float(args[1]))
        else:
            arm(args[0], float(args[1]))
    finally:
        rclpy.try_shutdown()
