"""Faults with real processes: evaluators and the evolver killed, hostile input, episode faults, clean stops."""

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PY, ROOT, Procs, log_generations, read_json, require_ros, ros_env, wait_for

from amfea_ros.core import load_engine
from amfea_ros.runlog import DEPLOYMENT_KEYS, read_records

SETTINGS = dict(tasks="reach-v3,push-v3", pop_per_task=6, generations=20, steps=150, seed=5, held_out_episodes=0)
"""One small run shared by the tests below; its no-ROS reference is computed once."""


@pytest.fixture(autouse=True)
def _ros():
    require_ros()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same run through the runner (engine + a process pool, no ROS): what every ROS run must reproduce."""
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    out = tmp_path_factory.mktemp("reference")
    run(Settings.from_flat(dict(output_dir=str(out), checkpoint_every=1, workers=2, **SETTINGS)))
    return read_records(out / "run_log.jsonl"), np.load(out / "checkpoint.npz")


def strip(records):
    return [{k: v for k, v in r.items() if k not in DEPLOYMENT_KEYS} for r in records]


def assert_same_as_reference(out, reference):
    records, ckpt = reference
    assert strip(read_records(out / "run_log.jsonl")) == strip(records)
    got = np.load(out / "checkpoint.npz")
    for key in ("pop_genes", "pop_ids", "pop_fitness", "pop_skill", "rmp"):
        np.testing.assert_array_equal(got[key], ckpt[key], err_msg=key)


def total_individuals():
    return 2 * SETTINGS["pop_per_task"] * (SETTINGS["generations"] + 1)


def test_evaluator_killed_mid_generation_run_completes_exactly_once_and_restart_rejoins(tmp_path, reference):
    out = tmp_path / "run"
    procs = Procs(ros_env(65, tmp_path), tmp_path / "logs")
    try:
        procs.node("e0", "evaluator", evaluator_id="e0", workers=0)
        procs.node("e1", "evaluator", evaluator_id="e1", workers=0)
        evolver = procs.node("evolver", "evolver", output_dir=str(out), lease_size=2, evaluator_timeout_s=1.5,
                             **SETTINGS)
        wait_for(lambda: log_generations(out / "run_log.jsonl") >= 2, 120, "generation 1", procs)
        wait_for(lambda: "at work for run" in procs.log("e0").split("ready", 1)[-1], 30, "e0 at work", procs)
        procs.procs["e0"].send_signal(signal.SIGKILL)  # mid-generation: leases in flight are lost with it
        procs.procs["e0"].wait()
        wait_for(lambda: "vanished" in procs.log("evolver"), 30, "the evolver to notice", procs)
        procs.node("e0_restarted", "evaluator", evaluator_id="e0", workers=0)
        assert evolver.wait(timeout=240) == 0, procs.log("evolver")
        restarted_log = procs.log("e0_restarted")
    finally:
        procs.stop_all()
    log = procs.log("evolver")
    assert "evaluator e0 vanished" in log and "individuals back in the queue" in log
    assert "at work for run" in restarted_log.split("ready", 1)[-1], "the restarted evaluator got no work"
    summary = read_json(out / "summary.json")
    assert sum(summary["evaluations_by_evaluator"].values()) == total_individuals()  # none lost, none twice
    assert summary["reassigned"] > 0
    assert_same_as_reference(out, reference)


def test_evolver_killed_resumes_from_checkpoint_and_matches_uninterrupted_run(tmp_path, reference):
    out = tmp_path / "run"
    procs = Procs(ros_env(66, tmp_path), tmp_path / "logs")
    try:
        procs.node("e0", "evaluator", evaluator_id="e0", workers=0)
        procs.node("e1", "evaluator", evaluator_id="e1", workers=0)
        first = procs.node("evolver", "evolver", output_dir=str(out), checkpoint_every=2, **SETTINGS)
        wait_for(lambda: log_generations(out / "run_log.jsonl") >= 5, 180, "generation 4", procs)
        first.send_signal(signal.SIGKILL)
        first.wait()
        # what a kill leaves on disk is whole: the checkpoint loads, the log parses (a torn last line is dropped)
        saved = load_engine(out / "checkpoint")
        assert saved.generation >= 2 and saved.generation % 2 == 0
        assert all(json.loads(line) for line in (out / "run_log.jsonl").read_text().splitlines()[:-1])
        second = procs.node("evolver2", "evolver", output_dir=str(out), checkpoint_every=2, resume=True,
                            **SETTINGS)
        assert second.wait(timeout=240) == 0, procs.log("evolver2")
    finally:
        procs.stop_all()
    assert f"resumed at generation {saved.generation}" in procs.log("evolver2")
    assert_same_as_reference(out, reference)


def test_bad_input_on_every_topic_and_service_is_rejected_counted_and_changes_nothing(tmp_path, reference):
    out = tmp_path / "run"
    procs = Procs(ros_env(67, tmp_path), tmp_path / "logs")
    try:
        procs.node("e0", "evaluator", evaluator_id="e0", max_parameters=200_000)
        procs.node("policy_server", "policy_server")
        procs.node("arm", "arm_sim", task="reach-v3", seed=5, steps=150)
        procs.start("fuzz", ["tests/ros_fuzz.py", str(tmp_path / "fuzz.json"), "150"])
        wait_for(lambda: "ready" in procs.log("fuzz"), 60, "the fuzzer to start", procs)
        evolver = procs.node("evolver", "evolver", output_dir=str(out), lease_size=2, evaluator_timeout_s=1.5,
                             linger_s=6.0, **SETTINGS)
        assert evolver.wait(timeout=300) == 0, procs.log("evolver")
        wait_for(lambda: procs.procs["fuzz"].poll() is not None, 60, "the fuzzer to finish", procs)
        alive = {name: procs.procs[name].poll() is None for name in ("e0", "policy_server", "arm")}
    finally:
        procs.stop_all()
    assert all(alive.values()), alive  # nothing crashed
    fuzz = read_json(tmp_path / "fuzz.json")
    assert set(fuzz["sent"]) == {"evolver", "evaluator", "policy_server", "duplicate"}, fuzz["sent"]
    diag = fuzz["diag"]

    def rejected(node, reason):
        return int(diag.get(f"amfea/{node}", {}).get(f"rejected.{reason}", 0))

    for reason in ("foreign_run", "unknown_lease", "unknown_evaluator", "wrong_evaluator", "stale_generation",
                   "wrong_length", "wrong_ids", "non_finite", "bad_success", "bad_heartbeat", "duplicate"):
        assert rejected("evolver", reason) >= 1, (reason, diag.get("amfea/evolver"))
    assert rejected("evolver", "non_finite") >= 2
    for reason in ("unknown_task", "bad_architecture", "wrong_length", "non_finite", "bad_settings", "oversized",
                   "not_addressed_here"):
        assert rejected("evaluator/e0", reason) >= 1, (reason, diag.get("amfea/evaluator/e0"))
    for reason in ("bad_tasks", "unknown_task", "bad_architecture", "non_finite", "bad_parameters"):
        assert rejected("policy_server", reason) >= 1, (reason, diag.get("amfea/policy_server"))
    assert rejected("policy_server", "bad_observation") + rejected("policy_server", "no_policy") >= 3
    assert rejected("arm_sim", "bad_action") >= 2, diag.get("amfea/arm_sim")
    assert [ok for ok, _ in fuzz["answers"]] == [False, False, False]
    log = procs.log("evolver")
    assert "rejected (stale_generation" in log and "rejected (duplicate" in log
    assert "rejected (oversized" in procs.log("e0")
    assert_same_as_reference(out, reference)  # nothing of it entered the population


def test_episode_faults_get_the_fault_fitness_and_the_evaluator_carries_on(tmp_path):
    out = tmp_path / "run"
    env = dict(ros_env(68, tmp_path), AMFEA_INJECT_FAULTS="exception@3,nan_obs@5,unstable@7")
    procs = Procs(env, tmp_path / "logs")
    try:
        procs.node("e0", "evaluator", evaluator_id="e0", workers=0)
        evolver = procs.node("evolver", "evolver", output_dir=str(out), tasks="reach-v3", pop_per_task=4,
                             generations=2, steps=60, seed=1)
        assert evolver.wait(timeout=180) == 0, procs.log("evolver")
        alive = procs.procs["e0"].poll() is None
    finally:
        procs.stop_all()
    assert alive
    log = procs.log("e0")
    assert "injected fault: exception inside env.step; fitness -1.0 (fault)" in log
    assert "non-finite observation or reward at step 9; fitness -1.0 (fault)" in log
    assert "MuJoCo reported an unstable simulation" in log
    assert log.count("(fault)") == 3
    assert procs.log("evolver").count("faulted") == 3
    summary = read_json(out / "summary.json")
    assert summary["generations"] == 2 and sum(summary["evaluations_by_evaluator"].values()) == 12


def shm_files_of(pids) -> set[str]:
    """The files of /dev/shm these processes map or hold open: the Fast DDS segments (and their lock files) that
    they made or joined. Tests of other domains run side by side, so a leak is judged on these alone."""
    names = set()
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
                if "/dev/shm/" in line:
                    names.add(line.split("/dev/shm/", 1)[1].split()[0])
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    names.add(target[len("/dev/shm/"):].split()[0])
        except OSError:  # it exited meanwhile
            continue
    return names


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_bringup_within_5_s_without_orphans_or_shm_leaks(tmp_path, sig):
    out = tmp_path / "run"
    domain = 69 if sig == signal.SIGINT else 70
    procs = Procs(ros_env(domain, tmp_path), tmp_path / "logs")
    try:
        bringup = procs.start("bringup", [
            "launch_scripts/bringup.py", "--tasks", "reach-v3,push-v3", "--pop-per-task", "6", "--generations",
            "500", "--steps", "80", "--evaluators", "2", "--arm", "reach-v3", "--shm", "--domain-id", str(domain),
            "--output-dir", str(out), "--checkpoint-every", "1000",
        ])
        wait_for(lambda: log_generations(out / "run_log.jsonl") >= 2, 120, "generation 1", procs)
        pids = read_json(out / "pids.json")
        shm = shm_files_of(pids.values())
        logged = log_generations(out / "run_log.jsonl")
        sent = time.monotonic()
        bringup.send_signal(sig)
        code = bringup.wait(timeout=30)
        took = time.monotonic() - sent
    finally:
        procs.stop_all()
    assert code == 128 + sig, procs.log("bringup")
    assert took <= 5.0, f"bringup took {took:.1f} s to stop"
    children = {name: pid for name, pid in pids.items() if name != "bringup"}
    assert set(children) >= {"evolver", "evaluator_0", "evaluator_1", "policy_server", "arm_sim"}
    for name, pid in children.items():
        assert not os.path.exists(f"/proc/{pid}"), f"{name} (pid {pid}) still exists"
    # Fast DDS keeps one small lock file per port (fastrtps_port<N>, reused by the next participant on that port,
    # also after a clean exit); what a dirty exit leaks are the memory segments: none of the suite's may be left.
    assert any("fastrtps_" in f for f in shm), shm  # (--shm: the suite's participants had segments)
    leaked = [f for f in shm if (("fastrtps_" in f and "fastrtps_port" not in f) or "fast_datasharing" in f)
              and os.path.exists(f"/dev/shm/{f}")]
    assert not leaked, leaked
    engine = load_engine(out / "checkpoint")  # flushed on stop, although checkpoint_every is 1000
    assert engine.generation >= logged - 1
    assert "interrupted by" in procs.log("bringup")


def test_a_teardown_that_hangs_ends_with_the_nodes_code_and_removes_its_shared_memory_segments(tmp_path):
    """rclpy's teardown may not return (a recorder held a stopped bringup for 5 s, until its SIGKILL): once the
    node has closed, its process exits with its code within TEARDOWN_S, its DDS segments removed, its ports' lock
    files kept. Here the teardown is a sleep, and the segments files this process maps as Fast DDS maps them."""
    pid_tag = f"{os.getpid()}_{time.monotonic_ns()}"
    segment, port = f"/dev/shm/fastrtps_test{pid_tag}", f"/dev/shm/fastrtps_port_test{pid_tag}"
    script = f"""
import mmap, time
from amfea_ros.nodes.common import TeardownWatchdog, own_shm_segments
maps = []
for path in ({segment!r}, {port!r}):
    with open(path, "wb") as f:
        f.write(b"x" * 4096)
    with open(path, "r+b") as f:
        maps.append(mmap.mmap(f.fileno(), 4096))
assert own_shm_segments() == [{segment!r}], own_shm_segments()
with TeardownWatchdog(lambda: 130, seconds=0.5):
    time.sleep(60)
"""
    try:
        started = time.monotonic()
        done = subprocess.run([PY, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=30)
        took = time.monotonic() - started
        assert done.returncode == 130, done.stderr
        assert "teardown did not end within 0.5 s" in done.stderr and took < 20
        assert not os.path.exists(segment) and os.path.exists(port)
    finally:
        for path in (segment, port):
            if os.path.exists(path):
                os.unlink(path)


def test_isolation_defaults_keep_the_graph_on_localhost_and_a_nonzero_domain():
    import importlib.util

    from amfea_ros.nodes.common import isolation_defaults

    assert isolation_defaults({}) == ("42", "LOCALHOST")
    assert isolation_defaults({"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) == ("7", "SUBNET")
    spec = importlib.util.spec_from_file_location("bringup", ROOT / "launch_scripts" / "bringup.py")
    bringup = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bringup)
    _, defaults = bringup.parse_args([])
    assert defaults.discovery == "LOCALHOST"
    assert bringup.graph_domain(defaults.domain_id, {}) == 42  # unset: 42, not ROS's open default 0
    assert bringup.graph_domain(defaults.domain_id, {"ROS_DOMAIN_ID": "7"}) == 7  # the user's shell is honoured
    assert bringup.graph_domain(9, {"ROS_DOMAIN_ID": "7"}) == 9


def test_bringup_reports_a_dead_evaluator_and_stops_when_none_is_left(tmp_path):
    out = tmp_path / "run"
    procs = Procs(ros_env(71, tmp_path), tmp_path / "logs")
    try:
        bringup = procs.start("bringup", [
            "launch_scripts/bringup.py", "--tasks", "reach-v3,push-v3", "--pop-per-task", "4", "--generations", "500",
            "--steps", "30", "--evaluators", "2", "--domain-id", "71", "--output-dir", str(out), "--quiet",
            "--no-policy-server", "--held-out-episodes", "1",
        ])
        wait_for(lambda: log_generations(out / "run_log.jsonl") >= 2, 120, "generation 1", procs)
        pids = read_json(out / "pids.json")
        os.kill(pids["evaluator_0"], signal.SIGKILL)  # a child of our bringup: killed by its PID
        wait_for(lambda: "evaluator_0 exited with code -9" in procs.log("bringup"), 30, "the report", procs)
        assert bringup.poll() is None  # one evaluator is left: the run goes on
        os.kill(pids["evaluator_1"], signal.SIGKILL)
        code = bringup.wait(timeout=60)
    finally:
        procs.stop_all()
        if shutil.which("fastdds"):  # the killed evaluators' shared-memory segments (only dead ones are removed)
            subprocess.run(["fastdds", "shm", "clean"], capture_output=True, timeout=60)
    log = procs.log("bringup")
    assert code == 1, log
    assert "error: all 2 evaluators exited; nothing is left to evaluate the run" in log
    assert "the end of" in log and "evaluator_1.log" in log
    for name, pid in pids.items():
        if name != "bringup":
            assert not os.path.exists(f"/proc/{pid}"), f"{name} (pid {pid}) still exists"


def test_evolver_warns_in_its_log_and_on_diagnostics_while_no_evaluator_is_there(tmp_path):
    procs = Procs(ros_env(79, tmp_path), tmp_path / "logs")
    try:
        procs.start("diag", ["tests/ros_probe.py", "diagnostics", str(tmp_path / "diag.json"), "60", "amfea/evolver"])
        wait_for(lambda: "ready" in procs.log("diag"), 60, "the probe to subscribe", procs)
        procs.node("evolver", "evolver", output_dir=str(tmp_path / "run"), generations=1, no_evaluator_warning_s=1.0,
                   peer_check_s=0.0)
        wait_for(lambda: "no evaluator has been seen for" in procs.log("evolver"), 60, "the warning", procs)
        wait_for(lambda: procs.procs["diag"].poll() is not None, 60, "a WARN status on /diagnostics", procs)
    finally:
        procs.stop_all()
    status = read_json(tmp_path / "diag.json")
    assert status["level"] == "WARN" and "no evaluator for" in status["message"], status
