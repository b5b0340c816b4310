"""Two hosts, simulated with network namespaces (../shared/PLATFORM_NOTES.md): an evaluator on the other host with a
copy of the run's key joins over SUBNET and does the run's work; one with another key cannot change the run; a
second evolver on the other host, same domain and namespace, is refused by the claim; without multicast, only a
client of Fast DDS's discovery servers joins, through the second of a redundant pair while the first is dead, and
the run outlives both servers. Needs root and `ip netns`."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
from ros_helpers import PY, ROOT, read_json, require_ros, wait_for, wait_until

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.processes import (
    DISCOVERY_SERVER_READY,
    Children,
    discovery_server_command,
    ros_environment,
)
from amfea_ros.orchestration.rundir import READY
from amfea_ros.runlog import read_records


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


def two_hosts(subnet: str, multicast: bool, suffix: str):
    """Two network namespaces joined by a veth pair (``subnet``.1 and .2), with multicast routes for DDS's simple
    discovery or without (a cloud network); deleted after."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 (ip netns)")
    tag = str(os.getpid() % 100000) + suffix
    a, b = f"amfA{tag}", f"amfB{tag}"
    try:
        ip("netns", "add", a)
    except (subprocess.CalledProcessError, OSError) as exc:
        pytest.skip(f"ip netns unavailable here: {exc}")
    try:
        ip("netns", "add", b)
        ip("link", "add", f"va{tag}", "type", "veth", "peer", "name", f"vb{tag}")
        ip("link", "set", f"va{tag}", "netns", a)
        ip("link", "set", f"vb{tag}", "netns", b)
        ip("-n", a, "addr", "add", f"{subnet}.1/24", "dev", f"va{tag}")
        ip("-n", b, "addr", "add", f"{subnet}.2/24", "dev", f"vb{tag}")
        for ns, dev in ((a, f"va{tag}"), (b, f"vb{tag}")):
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", ns, "link", "set", dev, "up")
            if multicast:
                ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield a, b
    finally:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


@pytest.fixture
def hosts():
    yield from two_hosts("10.78.0", True, "")


@pytest.fixture
def hosts_without_multicast():
    yield from two_hosts("10.79.0", False, "n")


def test_a_keyed_evaluator_on_another_host_does_the_work_and_others_cannot_change_the_run(hosts, tmp_path):
    require_ros()
    host_a, host_b = hosts
    key = auth.create_key(tmp_path / "run.key")
    copy = tmp_path / "copy_on_b.key"
    shutil.copy(key, copy)
    wrong = auth.create_key(tmp_path / "wrong.key")
    base = ros_environment(105, "SUBNET", tmp_path / "ros_log")
    env_a = {**base, "AMFEA_LOCK_DIR": str(tmp_path / "locks_a")}
    env_b = {**base, "AMFEA_LOCK_DIR": str(tmp_path / "locks_b")}
    suite = Children(base, tmp_path / "logs")

    def node(name, host, env, module, **params):
        cmd = ["ip", "netns", "exec", host, PY, "-m", f"amfea_ros.nodes.{module}", "--ros-args"]
        for k, v in params.items():
            cmd += ["-p", f"{k}:={v}"]
        return suite.start(name, cmd, cwd=ROOT, env=env)

    out = tmp_path / "run"
    try:
        evolver = node("evolver", host_a, env_a, "evolver", output_dir=str(out), tasks="reach-v3,window-close-v3",
                       pop_per_task=4, generations=30, steps=30, held_out_episodes=0, key_file=str(key))
        wait_for(lambda: READY in suite.log("evolver"), 90, "the evolver on host A")
        node("outsider", host_b, env_b, "evaluator", evaluator_id="outsider", key_file=str(wrong))
        wait_for(lambda: "rejected (bad_mac" in suite.log("evolver"), 90, "the outsider's heartbeats refused")
        node("member", host_b, env_b, "evaluator", evaluator_id="member", key_file=str(copy))
        second = node("evolver_b", host_b, env_b, "evolver", output_dir=str(tmp_path / "b"), tasks="reach-v3",
                      generations=10, pop_per_task=4, steps=30, peer_check_s=8.0, key_file=str(copy))
        assert second.wait(timeout=120) == 2, suite.log("evolver_b")
        assert evolver.wait(timeout=240) == 0, suite.log("evolver")
    finally:
        suite.stop()
    assert "another evolver holds namespace /" in suite.log("evolver_b") and not (tmp_path / "b").exists()
    # the member may hear the refused evolver's claim first: it follows the owner's once that arrives, and takes up
    # the leases that came in between (none waits out lease_timeout_s at the evolver)
    assert "timed out" not in suite.log("evolver"), suite.log("evolver")[-3000:]
    summary = read_json(out / "summary.json")
    assert summary["complete"] and set(summary["evaluations_by_evaluator"]) == {"member"}, summary
    assert len(read_records(out / "run_log.jsonl")) == 31
    assert summary["rejected"].get("bad_mac", 0) > 0  # the outsider's heartbeats
    assert "does not verify with this node's run key" in suite.log("outsider")


def test_without_multicast_only_the_discovery_server_joins_the_other_host(hosts_without_multicast, tmp_path):
    """No multicast route (most clouds): an evaluator on host B with simple discovery never finds the evolver on host
    A (the control); one that is a client of a redundant pair of discovery servers on A, one participant on 2
    workers, joins through the second server while the first is dead and does the run's work to its end, with both
    servers killed mid-run. A process started while no server runs finds no one (docs/cluster.md)."""
    require_ros()
    host_a, host_b = hosts_without_multicast
    key = auth.create_key(tmp_path / "run.key")
    addresses = ["10.79.0.1:11921", "10.79.0.1:11922"]
    base = ros_environment(107, "SUBNET", tmp_path / "ros_log")
    clients = {**base, "ROS_DISCOVERY_SERVER": ";".join(addresses)}
    suite = Children(base, tmp_path / "logs")

    def start(name, host, env, args):
        return suite.start(name, ["ip", "netns", "exec", host, *args], cwd=ROOT, env=env)

    def node(name, host, env, module, **params):
        cmd = [PY, "-m", f"amfea_ros.nodes.{module}", "--ros-args"]
        for k, v in params.items():
            cmd += ["-p", f"{k}:={v}"]
        return start(name, host, env, cmd)

    def server(i: int, name: str):
        cmd, extra = discovery_server_command(addresses[i], i)
        proc = start(name, host_a, {**base, **extra}, cmd)
        wait_for(lambda: DISCOVERY_SERVER_READY in suite.log(name), 30, f"discovery server {name} on host A")
        return proc

    def evaluator(name, env, **params):
        node(name, host_b, {**env, "AMFEA_LOCK_DIR": str(tmp_path / "locks_b")}, "evaluator", evaluator_id=name,
             key_file=str(key), **params)
        wait_for(lambda: f"evaluator {name} ready" in suite.log(name), 60, f"evaluator {name} on host B")

    out, log = tmp_path / "run", tmp_path / "run" / "run_log.jsonl"
    generations = lambda: len(read_records(log)) if log.exists() else 0  # noqa: E731
    joined = lambda name: f"evaluator {name} joined" in suite.log("evolver")  # noqa: E731
    try:
        servers = [server(0, "server0"), server(1, "server1")]
        evolver = node("evolver", host_a, {**clients, "AMFEA_LOCK_DIR": str(tmp_path / "locks_a")}, "evolver",
                       output_dir=str(out), tasks="reach-v3,window-close-v3", pop_per_task=4, generations=120,
                       steps=150, held_out_episodes=0, key_file=str(key))
        wait_for(lambda: READY in suite.log("evolver"), 90, "the evolver on host A")
        evaluator("simple", base)
        assert wait_until(lambda: generations() or joined("simple"), 20) is None, \
            "an evaluator with simple discovery reached host A without multicast"
        servers[0].kill()  # SIGKILL: the first server of the pair is gone before the client starts
        servers[0].wait(timeout=30)
        evaluator("client", clients, workers=2)
        wait_for(lambda: generations() >= 3, 120, "generation 2, through the second server")
        servers[1].kill()  # and the second, mid-run
        servers[1].wait(timeout=30)
        killed_at = generations()
        evaluator("late", clients, workers=0)  # started while no server runs: it finds no one
        late_up_at = generations()
        assert wait_until(lambda: joined("late"), 10) is None, "an evaluator joined with no discovery server running"
        assert evolver.wait(timeout=300) == 0, suite.log("evolver")
    finally:
        suite.stop()
    summary = read_json(out / "summary.json")
    assert summary["complete"] and len(read_records(log)) == 121, summary
    assert late_up_at < 110, (killed_at, late_up_at)  # the late evaluator was up with generations left to join
    assert set(summary["evaluations_by_evaluator"]) == {"client"}, summary
    assert not joined("simple") and not joined("late") and "2 workers)" in suite.log("evolver")
    assert "2 worker processes" in suite.log("client")
