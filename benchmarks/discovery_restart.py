"""A discovery server restarted mid-run: does a participant started while it was down find the others?

On loopback, UDP only, its own domain: Fast DDS's discovery server on one port; a publisher (a client of it)
publishing every 0.2 s; the server killed; a subscriber (a client too) started while it is down; the server started
again on the same address and id after ``down`` seconds. What is measured is how long after the restart the
subscriber gets its first sample, or that it got none within ``--wait`` seconds. Each case runs with the server's
profile as Fast DDS ships it (a 20 s lease) and with the suite's (transport/discovery_server.xml: a 3 s lease), for
restarts sooner and later than that lease.

    python -m benchmarks.discovery_restart --json docs/results/bench_discovery_restart.json
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.orchestration.processes import DISCOVERY_SERVER_READY, Children, discovery_server_command

from .common import table, write_json

PUBLISHER = """
import rclpy
from std_msgs.msg import String
rclpy.init(); node = rclpy.create_node("restart_pub"); pub = node.create_publisher(String, "restart_chat", 10)
node.create_timer(0.2, lambda: pub.publish(String(data="sample")))
rclpy.spin(node)
"""
SUBSCRIBER = """
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init(); node = rclpy.create_node("restart_sub")
node.create_subscription(String, "restart_chat", lambda m: (print(f"received {time.time():.3f}", flush=True),
                         sys.exit(0)), 10)
while True:
    rclpy.spin_once(node, timeout_sec=0.2)
"""


def wait_log(suite: Children, name: str, text: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in suite.log(name):
            return True
        time.sleep(0.05)
    return False


def case(profile: str, down_s: float, wait_s: float, domain: int, port: int, tmp: Path) -> dict:
    address = f"127.0.0.1:{port}"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_DISCOVERY_SERVER": address, "ROS_LOG_DIR": str(tmp),
           "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "PYTHONUNBUFFERED": "1"}
    suite = Children(env, tmp / f"logs_{profile}_{down_s:g}")
    cmd, extra = discovery_server_command(address, 0)
    if profile == "fast_dds_default":
        cmd = cmd[: cmd.index("-x")]
    try:
        server = suite.start("server", cmd, env={**env, **extra})
        assert wait_log(suite, "server", DISCOVERY_SERVER_READY, 20), suite.log("server")
        suite.start("publisher", [sys.executable, "-c", PUBLISHER])
        suite.start("probe", [sys.executable, "-c", SUBSCRIBER])  # the graph works before the kill
        matched_before = wait_log(suite, "probe", "received", 30)
        server.kill()
        server.wait(timeout=10)
        suite.start("late", [sys.executable, "-c", SUBSCRIBER])
        time.sleep(down_s)
        suite.start("server_again", cmd, env={**env, **extra})
        back = time.time()
        assert wait_log(suite, "server_again", DISCOVERY_SERVER_READY, 20), suite.log("server_again")
        got = wait_log(suite, "late", "received", wait_s)
        after = float(suite.log("late").split("received ", 1)[1].split()[0]) - back if got else None
    finally:
        suite.stop()
    return {"profile": profile, "down_s": down_s, "matched_before_kill": matched_before, "joined": got,
            "joined_after_restart_s": after, "waited_s": wait_s}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--down", type=float, nargs="*", default=[1.0, 5.0, 25.0], help="seconds the server is down")
    p.add_argument("--wait", type=float, default=40.0, help="seconds to wait for the late sample after a restart")
    p.add_argument("--domain", type=int, default=88)
    p.add_argument("--port", type=int, default=11977)
    p.add_argument("--json", default="")
    a = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="amfea_restart_") as tmp:
        for profile in ("fast_dds_default", "suite"):
            for down in a.down:
                row = case(profile, down, a.wait, a.domain, a.port, Path(tmp))
                rows.append(row)
                print(row, flush=True)
    print(table(["server profile", "down s", "late participant joined", "after the restart s"],
                [(r["profile"], r["down_s"], r["joined"], "–" if r["joined_after_restart_s"] is None
                  else f"{r['joined_after_restart_s']:.1f}") for r in rows]))
    write_json(a.json, {"rows": rows, "wait_s": a.wait})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
