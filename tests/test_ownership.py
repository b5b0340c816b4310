"""One owner per namespace, with real processes: a second run refused under full CPU load (the host's lock), a second
evolver on "another host" refused by the claim, a killed evolver's claim blocking no longer than its lease, and a
Ctrl-C'd bringup run resumed from its folder alone."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PY, ROOT, Procs, log_generations, read_json, require_ros, ros_env, wait_for

from amfea_ros.orchestration.locks import LOCK_DIR_ENV
from amfea_ros.orchestration.rundir import READY
from amfea_ros.runlog import read_records

TINY = ["--tasks", "reach-v3,window-close-v3", "--pop-per-task", "4", "--steps", "30", "--held-out-episodes", "1",
        "--held-out-every", "0", "--evaluators", "1"]


@pytest.fixture(autouse=True)
def _ros():
    require_ros()


def bringup(procs: Procs, name: str, *args: str, cwd: Path) -> subprocess.Popen:
    log = open(procs.log_dir / f"{name}.log", "w")
    proc = subprocess.Popen([PY, str(ROOT / "launch_scripts" / "bringup.py"), *args], cwd=cwd, env=procs.env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    log.close()
    procs.procs[name] = proc
    return proc


def run_folders(cwd: Path) -> list[Path]:
    runs = cwd / "runs"
    return sorted(p for p in runs.iterdir() if p.name != "latest") if runs.exists() else []


def test_a_second_run_in_the_namespace_is_refused_10_of_10_under_full_cpu_load(tmp_path):
    procs = Procs(ros_env(81, tmp_path), tmp_path / "logs")
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        first = bringup(procs, "first", *TINY, "--generations", "100000", "--domain-id", "81", cwd=tmp_path)
        wait_for(lambda: run_folders(tmp_path) and log_generations(run_folders(tmp_path)[0] / "run_log.jsonl") >= 1,
                 180, "the first run's generation 0", procs)
        folder = run_folders(tmp_path)[0]
        for i in range(10):
            second = bringup(procs, f"second_{i}", *TINY, "--generations", "100000", "--domain-id", "81",
                             cwd=tmp_path)
            assert second.wait(timeout=120) == 2, procs.log(f"second_{i}")
            last = procs.log(f"second_{i}").strip().splitlines()[-1]
            assert "in use" in last and "checkpoint" not in last, last
            assert run_folders(tmp_path) == [folder], "a refused run wrote a folder"
        assert first.poll() is None, procs.log("first")
        first.send_signal(signal.SIGINT)
        assert first.wait(timeout=30) == 130, procs.log("first")
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        procs.stop_all()
    summary = read_json(folder / "summary.json")
    assert summary["complete"] is False and "foreign_run" not in summary["rejected"], summary


def test_a_second_evolver_on_another_host_is_refused_by_the_claim(tmp_path):
    """Two lock folders stand for two hosts (the host lock cannot decide): the claim on the graph does."""
    env = ros_env(82, tmp_path)
    procs = Procs(env, tmp_path / "logs")
    host_a = {**env, LOCK_DIR_ENV: str(tmp_path / "locks_a")}
    host_b = {**env, LOCK_DIR_ENV: str(tmp_path / "locks_b")}
    try:
        procs.node("evolver_a", "evolver", env=host_a, output_dir=str(tmp_path / "a"), tasks="reach-v3",
                   generations=1000, pop_per_task=4, steps=30)
        wait_for(lambda: READY in procs.log("evolver_a"), 60, "the first evolver", procs)
        second = procs.node("evolver_b", "evolver", env=host_b, output_dir=str(tmp_path / "b"), tasks="reach-v3",
                            generations=1000, pop_per_task=4, steps=30, peer_check_s=5.0)
        assert second.wait(timeout=60) == 2, procs.log("evolver_b")
        assert "another evolver holds namespace /" in procs.log("evolver_b")
        assert not (tmp_path / "b").exists(), "the refused evolver wrote its folder"
        assert procs.procs["evolver_a"].poll() is None
    finally:
        procs.stop_all()


def test_two_evolvers_starting_together_leave_exactly_one(tmp_path):
    env = ros_env(83, tmp_path)
    procs = Procs(env, tmp_path / "logs")
    try:
        for host in ("a", "b"):
            procs.node(f"evolver_{host}", "evolver", env={**env, LOCK_DIR_ENV: str(tmp_path / f"locks_{host}")},
                       output_dir=str(tmp_path / host), tasks="reach-v3", generations=1000, pop_per_task=4,
                       steps=30)
        wait_for(lambda: any(p.poll() is not None for p in procs.procs.values()), 60, "one evolver to stop", procs)
        loser = next(n for n, p in procs.procs.items() if p.poll() is not None)
        winner = next(n for n in procs.procs if n != loser)
        assert procs.procs[loser].returncode == 2, procs.log(loser)
        assert "another evolver holds namespace" in procs.log(loser)
        wait_for(lambda: READY in procs.log(winner), 60, "the other evolver to own the namespace", procs)
        assert procs.procs[winner].poll() is None, procs.log(winner)
    finally:
        procs.stop_all()


def test_a_killed_evolvers_claim_blocks_a_new_run_no_longer_than_its_lease(tmp_path):
    env = ros_env(84, tmp_path)
    procs = Procs(env, tmp_path / "logs")
    lease = 3.0
    try:
        started = time.monotonic()
        first = procs.node("first", "evolver", output_dir=str(tmp_path / "a"), tasks="reach-v3", generations=1000,
                           pop_per_task=4, steps=30, claim_lease_s=lease)
        wait_for(lambda: READY in procs.log("first"), 60, "the first evolver", procs)
        start_up = time.monotonic() - started  # imports, rclpy, the watch for other claims: on this machine, now
        first.kill()
        first.wait()
        started = time.monotonic()
        procs.node("second", "evolver", output_dir=str(tmp_path / "b"), tasks="reach-v3", generations=1000,
                   pop_per_task=4, steps=30, claim_lease_s=lease)
        wait_for(lambda: READY in procs.log("second"), 60, "the second evolver", procs)
        waited = time.monotonic() - started
    finally:
        procs.stop_all()
        if shutil.which("fastdds"):
            subprocess.run(["fastdds", "shm", "clean"], capture_output=True, timeout=60)
    # a start-up like the first one's, plus at most one lease (and a margin for a loaded machine)
    assert waited < 1.5 * start_up + lease + 5, (waited, start_up)


def test_ctrl_c_leaves_a_policy_per_task_and_resume_from_the_folder_alone_finishes(tmp_path):
    procs = Procs(ros_env(85, tmp_path), tmp_path / "logs")
    try:
        run = bringup(procs, "run", *TINY, "--generations", "400", "--domain-id", "85", cwd=tmp_path)
        wait_for(lambda: run_folders(tmp_path) and log_generations(run_folders(tmp_path)[0] / "run_log.jsonl") >= 6,
                 180, "generation 5", procs)
        run.send_signal(signal.SIGINT)
        assert run.wait(timeout=30) == 130, procs.log("run")
        folder = run_folders(tmp_path)[0]
        summary = read_json(folder / "summary.json")
        assert summary["complete"] is False and summary["stopped"] == "interrupted" and summary["generations"] >= 5
        for k, task in enumerate(["reach-v3", "window-close-v3"]):
            with np.load(folder / "best" / f"{k:02d}_{task}.npz") as policy:
                assert str(policy["task"]) == task and np.all(np.isfinite(policy["params"]))
        resumed = bringup(procs, "resumed", "--resume", "--output-dir", str(folder), "--generations", "12",
                          "--domain-id", "85", "--evaluators", "1", cwd=tmp_path)
        assert resumed.wait(timeout=240) == 0, procs.log("resumed")
    finally:
        procs.stop_all()
    records = read_records(folder / "run_log.jsonl")
    assert [r["generation"] for r in records] == list(range(13))
    config = json.loads((folder / "config.json").read_text())
    assert config["identity"]["starts"] == 2 and config["evaluation"]["steps"] == 30
    assert read_json(folder / "summary.json")["complete"] is True
    assert (folder / "logs.start1" / "evolver.log").exists() and (folder / "logs" / "evolver.log").exists()
