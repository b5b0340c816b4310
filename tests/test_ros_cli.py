"""What a ROS user types, with the real Jazzy CLI (../shared/ros2-tools/install puts ros2cli and launch into the
venv): every command of docs/ros_api.md's CLI block run verbatim against a running bringup, unique node names, a
second run on the same domain refused and one in its own namespace running beside it, ``ros2 run``, and
``ros2 launch`` of a tiny run that ends by itself."""

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from ros_helpers import ROOT, Procs, log_generations, read_json, require_ros, ros_env, wait_for

TASKS = "reach-v3,push-v3"


@pytest.fixture(autouse=True)
def _ros():
    require_ros()
    if shutil.which("ros2") is None:
        pytest.skip("the ros2 CLI is not installed (../shared/ros2-tools/install)")


def cli_env(domain: int, tmp_path):
    """The test's own domain and log dir, and amfea_ros registered for ros2 run / ros2 launch in this venv."""
    from amfea_ros.tools.ament import register

    register(sys.prefix)
    return dict(ros_env(domain, tmp_path), AMENT_PREFIX_PATH=sys.prefix)


def documented_commands() -> list[tuple[str, list[str]]]:
    text = (ROOT / "docs" / "ros_api.md").read_text()
    block = text.split("<!-- cli:begin -->", 1)[1].split("<!-- cli:end -->", 1)[0]
    out = []
    for line in block.splitlines():
        if line.startswith("ros2 "):
            command, gives = line.split("# gives:", 1)
            out.append((command.strip(), [g.strip() for g in gives.split(";")]))
    return out


def ros2(env, command: str, timeout: float = 60) -> str:
    """What a CLI call printed. A call that takes longer than ``timeout`` (the CLI's daemon starting on a loaded
    machine) printed nothing yet: the caller's deadline decides, as for any answer that is not there yet."""
    try:
        proc = subprocess.run(shlex.split(command), env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        return f"(no answer within {timeout:.0f} s: {exc.stdout or ''}{exc.stderr or ''})"
    return proc.stdout + proc.stderr


GRAPH = "ros2 node list --no-daemon --spin-time 3"
"""The graph as a new participant sees it: the CLI's default discovery window (0.5 s) lists a random part of a
suite's graph (one run needed 26 calls and 37 s for one complete list), so a wait for the whole graph could run out."""
DIRECT = "--no-daemon --spin-time 2"
"""A call to one node, as a new participant (the node found within 2 s, not the default 0.5)."""


def stop_daemon(env):
    """Verbatim commands spawn the CLI's daemon (one per domain); stop the one of this test's domain."""
    subprocess.run(["ros2", "daemon", "stop"], env=env, capture_output=True, timeout=60)


def bringup(procs, name, out, *extra, generations=2000):
    # evaluators silent for 30 s, not 5, count as gone: on a loaded machine two runs' seven processes share the
    # cores, and this test counts each run's evaluators (their timeouts are tests/test_ros.py's); a held-out lease
    # every generation (of one episode a task: the runs outlast the test by their generations, not by their cost)
    return procs.start(name, ["launch_scripts/bringup.py", "--tasks", TASKS, "--pop-per-task", "4", "--generations",
                              str(generations), "--steps", "30", "--evaluators", "2", "--held-out-episodes", "1",
                              "--held-out-every", "1", "--held-out-subset-episodes", "1", "--evaluator-timeout-s",
                              "30", "--output-dir", str(out), "--quiet", *extra])


def test_documented_commands_names_and_a_second_run_on_the_same_domain(tmp_path):
    domain = 74
    env = cli_env(domain, tmp_path)
    procs = Procs(dict(env, ROS_DOMAIN_ID=str(domain)), tmp_path / "logs")
    try:
        first = bringup(procs, "first", tmp_path / "first")  # no --domain-id: the shell's ROS_DOMAIN_ID is used
        wait_for(lambda: log_generations(tmp_path / "first" / "run_log.jsonl") >= 2, 120, "generation 1", procs)
        assert f"export ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in procs.log("first")
        with ThreadPoolExecutor(3) as pool:  # the commands query one graph, each waiting on its own answer
            waits = [pool.submit(wait_for, lambda c=command, g=gives: all(x in ros2(env, c) for x in g), 90,
                                 f"{command!r} to give {gives}", procs) for command, gives in documented_commands()]
            for done in waits:
                done.result()

        def whole_graph(out):  # a call may still list the graph before discovery is complete
            names = out.split()
            evaluators = sum(n.startswith("/evaluator_") for n in names)
            complete = evaluators == 2 and {"/evolver", "/policy_server"} <= set(names)
            return names if complete else None

        nodes = wait_for(lambda: whole_graph(ros2(env, GRAPH)), 60, "the graph's nodes", procs)
        assert len(nodes) == len(set(nodes)), nodes  # unique names

        # a second default run on the same domain is refused before it touches anything
        second = bringup(procs, "second", tmp_path / "second")
        assert second.wait(timeout=120) == 2
        assert "namespace / on ROS_DOMAIN_ID" in procs.log("second") and "--namespace" in procs.log("second")
        assert not (tmp_path / "second").exists()
        # with its own namespace it runs beside the first, on the same domain, and completes
        third = bringup(procs, "third", tmp_path / "third", "--namespace", "/run2", generations=2)
        assert third.wait(timeout=180) == 0, procs.log("third")
        assert "ros2 topic echo /run2/amfea/generation_stats" in procs.log("third")
        assert first.poll() is None  # the first run is still going
        first.send_signal(signal.SIGINT)
        assert first.wait(timeout=30) == 130
    finally:
        procs.stop_all()
        stop_daemon(env)
    # Neither run took the other's evaluators or results: each run's work was done by its own two evaluators only
    # (the two sets disjoint), no result was rejected, and once both of a run's evaluators had joined (the second
    # may join a generation or two after the first on a loaded machine) the run kept exactly those two.
    done_by = {}
    for run in ("first", "third"):
        records = [json.loads(line) for line in (tmp_path / run / "run_log.jsonl").read_text().splitlines()]
        assert not any(r.get("rejected") for r in records), (run, records[-1])
        joined = next((i for i, r in enumerate(records) if r["evaluators"] == 2), len(records))
        assert all(r["evaluators"] <= 2 for r in records) and all(r["evaluators"] == 2 for r in records[joined:]), \
            (run, [r["evaluators"] for r in records])
        done_by[run] = set(records[-1]["evaluations_by_evaluator"])
        assert 1 <= len(done_by[run]) <= 2, (run, done_by[run])
    assert len(done_by["first"]) == 2, done_by  # the long run had both of its evaluators at work
    assert not done_by["first"] & done_by["third"], done_by


def test_ros2_run_starts_a_node_by_package_and_a_stop_of_an_idle_one_is_clean(tmp_path):
    env = cli_env(75, tmp_path)
    procs = Procs(env, tmp_path / "logs")
    try:
        proc = procs.start("evaluator", ["-c", "import os, sys; os.execvp('ros2', sys.argv[1:])", "ros2", "run",
                                         "amfea_ros", "evaluator", "--ros-args", "-p", "evaluator_id:=cli-0"])
        wait_for(lambda: "/evaluator_cli_0" in ros2(env, GRAPH), 90, "ros2 run's node", procs)
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in its terminal: to ros2 run and the node it started
        assert proc.wait(timeout=30) == 0, procs.log("evaluator")  # idle: nothing was interrupted
    finally:
        procs.stop_all()


def test_ros2_launch_of_a_tiny_run_ends_by_itself_with_exit_0(tmp_path):
    env = cli_env(76, tmp_path)
    out = tmp_path / "run"
    log = tmp_path / "launch.log"
    started = time.monotonic()
    with open(log, "w") as f:
        proc = subprocess.Popen(["ros2", "launch", "amfea_ros", "amfea.launch.py", "evaluators:=2", f"tasks:={TASKS}",
                                 "pop_per_task:=4", "generations:=2", "steps:=30", "held_out_episodes:=1",
                                 f"output_dir:={out}", "linger_s:=0.5"], env=env, stdout=f,
                                stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path)
        try:
            code = proc.wait(timeout=240)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(timeout=30)
    text = log.read_text()
    assert code == 0, text[-3000:]
    assert read_json(out / "summary.json")["generations"] == 2
    for name in ("evolver", "policy_server", "evaluator_0", "evaluator_1"):
        assert re.search(rf"\[{name}-\d+\]: process has finished cleanly", text), (name, text[-3000:])
    assert "process has died" not in text
    assert time.monotonic() - started < 240


def test_an_evaluator_deactivated_with_ros2_lifecycle_leaves_the_run_and_comes_back(tmp_path):
    from amfea_ros.runlog import read_records

    env = cli_env(127, tmp_path)
    procs = Procs(env, tmp_path / "logs")
    log = tmp_path / "run" / "run_log.jsonl"

    def evaluators_in(n: int, after: int):  # a generation logged after ``after`` with n evaluators at work
        records = read_records(log) if log.exists() else []
        return len(records) > after and records[-1]["evaluators"] == n

    def lifecycle(node: str, transition: str, state: str) -> None:
        """The transition asked until the node is in ``state`` (a --no-daemon call that has not discovered the node
        yet says "Node not found": it is asked again; a transition taken already is not)."""
        def reached() -> bool:
            if state in ros2(env, f"ros2 lifecycle get {node} {DIRECT}"):
                return True
            ros2(env, f"ros2 lifecycle set {node} {transition} {DIRECT}")
            return state in ros2(env, f"ros2 lifecycle get {node} {DIRECT}")

        wait_for(reached, 90, f"{node} {state}", procs)

    try:
        # one run here: an evaluator silent for 10 s counts as gone (the run goes on without it 20 s sooner than
        # with the two-run test's 30 s)
        run = bringup(procs, "run", tmp_path / "run", "--evaluator-timeout-s", "10")
        wait_for(lambda: log_generations(log) >= 2, 120, "generation 1", procs)
        nodes = wait_for(lambda: [n for n in ros2(env, GRAPH).split()
                                  if n.startswith("/evaluator_")][:2] or None, 60, "the evaluators", procs)
        wait_for(lambda: "active [3]" in ros2(env, f"ros2 lifecycle get {nodes[0]} {DIRECT}"), 60,
                 "an active evaluator", procs)
        lifecycle(nodes[0], "deactivate", "inactive [2]")
        seen = log_generations(log)  # the run goes on without it, on the other evaluator alone
        wait_for(lambda: evaluators_in(1, seen + 1), 180, "generations with one evaluator", procs)
        lifecycle(nodes[0], "activate", "active [3]")
        seen = log_generations(log)
        wait_for(lambda: evaluators_in(2, seen), 180, "the evaluator back in the run", procs)
        assert run.poll() is None
        run.send_signal(signal.SIGINT)
        assert run.wait(timeout=30) == 130
    finally:
        procs.stop_all()
        stop_daemon(env)
    assert "inactive: " in procs.log("run") or any("inactive: " in p.read_text()
                                                   for p in (tmp_path / "run" / "logs").glob("evaluator_*.log"))
    records = read_records(log)
    assert not any(r.get("rejected") for r in records), records[-1]  # no reply of a dropped lease reached the run
