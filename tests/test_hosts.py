"""Two hosts, simulated with network namespaces (../shared/PLATFORM_NOTES.md): an evaluator on the other host with a
copy of the run's key joins over SUBNET and does the run's work; one with another key cannot change the run; a
second evolver on the other host, same domain and namespace, is refused by the claim. Needs root and `ip netns`."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
from ros_helpers import PY, ROOT, read_json, require_ros, wait_for

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.processes import Children, ros_environment
from amfea_ros.orchestration.rundir import READY
from amfea_ros.runlog import read_records


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


@pytest.fixture
def hosts():
    """Two network namespaces joined by a veth pair, with multicast routes for DDS discovery; deleted after."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 (ip netns)")
    tag = str(os.getpid() % 100000)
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
        ip("-n", a, "addr", "add", "10.78.0.1/24", "dev", f"va{tag}")
        ip("-n", b, "addr", "add", "10.78.0.2/24", "dev", f"vb{tag}")
        for ns, dev in ((a, f"va{tag}"), (b, f"vb{tag}")):
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield a, b
    finally:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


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
    summary = read_json(out / "summary.json")
    assert summary["complete"] and set(summary["evaluations_by_evaluator"]) == {"member"}, summary
    assert len(read_records(out / "run_log.jsonl")) == 31
    assert summary["rejected"].get("bad_mac", 0) > 0  # the outsider's heartbeats
    assert "does not verify with this node's run key" in suite.log("outsider")
