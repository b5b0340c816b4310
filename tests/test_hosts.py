"""Two hosts, simulated with network namespaces (../shared/PLATFORM_NOTES.md): an evaluator on the other host with a
copy of the run's key joins over SUBNET and does the run's work; one with another key cannot change the run; a
second evolver on the other host, same domain and namespace, is refused by the claim; without multicast, only a
client of Fast DDS's discovery servers joins, through the second of a redundant pair while the first is dead, and
the run outlives both servers. Needs root and `ip netns`."""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import pytest
from ros_helpers import PY, ROOT, read_json, require_ros, wait_for, wait_until

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.processes import (
    DISCOVERY_SERVER_READY,
    SERVER_LEASE_S,
    Children,
    discovery_server_command,
    ros_environment,
)
from amfea_ros.orchestration.rundir import READY
from amfea_ros.runlog import read_records


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


def two_hosts(subnet: str, suffix: str):
    """Two network namespaces joined by a veth pair (``subnet``.1 and .2), with multicast routes for DDS's simple
    discovery; deleted after."""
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
            ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield a, b
    finally:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


@pytest.fixture
def hosts():
    yield from two_hosts("10.78.0", "")


def routed_hosts(net: str, suffix: str):
    """A network without multicast, as most clouds are: host A on ``net``.1.0/24 and host B on ``net``.2.0/24, a
    router namespace between them that forwards unicast and, with no multicast router, no multicast
    (../shared/PLATFORM_NOTES.md). Yields the two hosts' names and addresses; deleted after."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 (ip netns)")
    tag = str(os.getpid() % 100000) + suffix
    a, b, r = f"amfA{tag}", f"amfB{tag}", f"amfR{tag}"
    try:
        ip("netns", "add", r)
    except (subprocess.CalledProcessError, OSError) as exc:
        pytest.skip(f"ip netns unavailable here: {exc}")
    try:
        for ns in (a, b):
            ip("netns", "add", ns)
        for ns in (a, b, r):
            ip("-n", ns, "link", "set", "lo", "up")
        for host, side, subnet in ((a, "a", 1), (b, "b", 2)):
            near, far = f"x{side}{tag}", f"y{side}{tag}"
            ip("link", "add", near, "type", "veth", "peer", "name", far)
            ip("link", "set", near, "netns", host)
            ip("link", "set", far, "netns", r)
            ip("-n", host, "addr", "add", f"{net}.{subnet}.2/24", "dev", near)
            ip("-n", r, "addr", "add", f"{net}.{subnet}.1/24", "dev", far)
            ip("-n", host, "link", "set", near, "up")
            ip("-n", r, "link", "set", far, "up")
            ip("-n", host, "route", "add", "default", "via", f"{net}.{subnet}.1")
        subprocess.run(["ip", "netns", "exec", r, "sysctl", "-q", "-w", "net.ipv4.ip_forward=1"], check=True,
                       capture_output=True, timeout=30)
        yield (a, f"{net}.1.2"), (b, f"{net}.2.2")
    finally:
        for ns in (a, b, r):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


@pytest.fixture
def hosts_without_multicast():
    yield from routed_hosts("10.79", "n")


UDP_ONLY = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
"""The namespaces share /dev/shm, which separate hosts do not: Fast DDS's shared-memory transport stays off."""


def test_a_keyed_evaluator_on_another_host_does_the_work_and_others_cannot_change_the_run(hosts, tmp_path):
    require_ros()
    host_a, host_b = hosts
    key = auth.create_key(tmp_path / "run.key")
    copy = tmp_path / "copy_on_b.key"
    shutil.copy(key, copy)
    wrong = auth.create_key(tmp_path / "wrong.key")
    base = ros_environment(105, "SUBNET", tmp_path / "ros_log", base={**os.environ, **UDP_ONLY})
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
    """No multicast (most clouds; two subnets behind a router): an evaluator on host B with simple discovery never
    finds the evolver on host A (the control); one that is a client of a redundant pair of discovery servers on A,
    one participant on 2 workers, joins through the second server while the first is dead and does the run's work
    to its end, with both servers killed mid-run. A process started while no server runs finds no one
    (docs/cluster.md)."""
    require_ros()
    (host_a, address_a), (host_b, _) = hosts_without_multicast
    key = auth.create_key(tmp_path / "run.key")
    addresses = [f"{address_a}:11921", f"{address_a}:11922"]
    base = ros_environment(107, "SUBNET", tmp_path / "ros_log", base={**os.environ, **UDP_ONLY})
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
        # the control: an evolver and an evaluator that both use simple discovery (a graph of their own, domain
        # 109), one on each side of the router, never meet; and an evaluator with simple discovery never reaches
        # the run of the discovery server's clients either
        control = {**base, "ROS_DOMAIN_ID": "109"}
        node("control_evolver", host_a, {**control, "AMFEA_LOCK_DIR": str(tmp_path / "locks_ca")}, "evolver",
             output_dir=str(tmp_path / "control"), tasks="reach-v3", pop_per_task=4, generations=2, steps=30,
             held_out_episodes=0, key_file=str(key))
        wait_for(lambda: READY in suite.log("control_evolver"), 90, "the control evolver on host A")
        evaluator("control_evaluator", {**control, "AMFEA_LOCK_DIR": str(tmp_path / "locks_cb")})
        evaluator("simple", base)
        assert wait_until(lambda: generations() or joined("simple"), 20) is None, \
            "an evaluator with simple discovery reached host A without multicast"
        control_log = tmp_path / "control" / "run_log.jsonl"
        assert "evaluator control_evaluator joined" not in suite.log("control_evolver"), suite.log("control_evolver")
        assert not (control_log.exists() and read_records(control_log)), \
            "an evolver and an evaluator with simple discovery met across the router"
        suite.stop(["control_evolver", "control_evaluator"])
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


REJOIN_S = 15.0
"""How soon after a discovery server is back an evaluator started while it was down joins the run (docs/cluster.md
promises this): measured about 1 s."""


def test_a_restarted_discovery_server_lets_a_late_evaluator_join_and_the_run_goes_on(hosts_without_multicast,
                                                                                   tmp_path):
    """Without multicast, one discovery server on host A: killed mid-run, the evaluator that had joined keeps working
    (generations go on); one started on host B while it is down finds no one; the server started again on the same
    address, once its lease has run out (SERVER_LEASE_S), introduces it within REJOIN_S and it takes work."""
    require_ros()
    (host_a, address_a), (host_b, _) = hosts_without_multicast
    key = auth.create_key(tmp_path / "run.key")
    address = f"{address_a}:11931"
    base = ros_environment(108, "SUBNET", tmp_path / "ros_log", base={**os.environ, **UDP_ONLY},
                           discovery_server=address)
    suite = Children(base, tmp_path / "logs")

    def start(name, host, args, env=base):
        return suite.start(name, ["ip", "netns", "exec", host, *args], cwd=ROOT, env=env)

    def server(name):
        cmd, extra = discovery_server_command(address, 0)
        proc = start(name, host_a, cmd, {**base, **extra})
        wait_for(lambda: DISCOVERY_SERVER_READY in suite.log(name), 30, f"discovery server {name} on host A")
        return proc

    def node(name, host, module, lock_dir, **params):
        cmd = [PY, "-m", f"amfea_ros.nodes.{module}", "--ros-args"]
        for k, v in params.items():
            cmd += ["-p", f"{k}:={v}"]
        return start(name, host, cmd, {**base, "AMFEA_LOCK_DIR": str(tmp_path / lock_dir)})

    out, log = tmp_path / "run", tmp_path / "run" / "run_log.jsonl"
    generations = lambda: len(read_records(log)) if log.exists() else 0  # noqa: E731
    joined = lambda name: f"evaluator {name} joined" in suite.log("evolver")  # noqa: E731
    try:
        first = server("server")
        node("evolver", host_a, "evolver", "locks_a", output_dir=str(out), tasks="reach-v3,window-close-v3",
             pop_per_task=4, generations=2000, steps=100, held_out_episodes=0, key_file=str(key))
        wait_for(lambda: READY in suite.log("evolver"), 90, "the evolver on host A")
        node("early", host_b, "evaluator", "locks_b", evaluator_id="early", key_file=str(key), workers=0)
        wait_for(lambda: generations() >= 3, 120, "generation 2, the early evaluator through the server")
        first.kill()
        first.wait(timeout=30)
        down_at = time.monotonic()
        node("late", host_b, "evaluator", "locks_c", evaluator_id="late", key_file=str(key), workers=0)
        # the documented restart, as soon as it may be (a restart sooner than the server's old lease strands late
        # participants: Fast DDS's own 20 s lease did here)
        time.sleep(max(0.0, SERVER_LEASE_S + 1.0 - (time.monotonic() - down_at)))
        assert not joined("late"), "an evaluator joined with no discovery server running"
        while_down = generations()
        server("server_again")
        back_at = time.monotonic()
        wait_for(lambda: "evaluator late ready" in suite.log("late"), 60, "the late evaluator up")
        wait_for(lambda: joined("late"), REJOIN_S, f"the late evaluator joined within {REJOIN_S:.0f} s of the restart")
        rejoin_s = time.monotonic() - back_at
        joined_at = generations()
        wait_for(lambda: generations() >= joined_at + 5, 60, "five generations with both evaluators")
        after = generations()
    finally:
        suite.stop()
    summary = read_json(out / "summary.json")
    assert while_down >= 3 and after > while_down, (while_down, after)  # the run went on through the restart
    assert set(summary["evaluations_by_evaluator"]) == {"early", "late"}, (summary["evaluations_by_evaluator"],
                                                                          rejoin_s)
