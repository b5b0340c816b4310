"""A finished run is the product: judged again by `evaluate` exactly as its summary, served by `bringup --serve`
without an evolver, the arm commanded as a ROS 2 action by an outside node with ordinary QoS; bad policy files are
refused, naming the file, with nothing started."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PY, ROOT, Procs, read_json, require_ros, ros_env, wait_for, wait_until

from amfea_ros.orchestration.policyfile import PolicyFileError, load_policies, load_policy
from amfea_ros.orchestration.rundir import READY

TASKS = "reach-v3,window-close-v3"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    """A short run through the runner: two tasks, a held-out evaluation of 3 episodes per task at the end."""
    out = tmp_path_factory.mktemp("finished") / "run"
    subprocess.run([PY, "-m", "amfea_ros.runner", "--tasks", TASKS, "--pop-per-task", "4", "--generations", "3",
                    "--steps", "60", "--held-out-episodes", "3", "--held-out-every", "0", "--workers", "2",
                    "--seed", "4", "--output-dir", str(out)], cwd=ROOT, check=True, capture_output=True, timeout=300)
    return out


def evaluate(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "amfea_ros.evaluate", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_evaluate_reproduces_the_summary_exactly_and_plots(finished_run, tmp_path):
    proc = evaluate(str(finished_run), "--json", "--plot", str(tmp_path / "judged.png"))
    assert proc.returncode == 0, proc.stderr
    judged = json.loads(proc.stdout.strip().splitlines()[-1])
    summary = read_json(finished_run / "summary.json")
    assert judged["held_out_success_per_task"] == summary["held_out_success_per_task"]
    assert judged["held_out_success"] == summary["held_out_success"] and judged["held_out_episodes"] == 3
    assert (tmp_path / "judged.png").stat().st_size > 10_000
    table = evaluate(str(finished_run / "best" / "01_window-close-v3.npz"), "--episodes", "2")
    assert table.returncode == 0 and "window-close-v3" in table.stdout and "held-out success" in table.stdout


def bad_files(finished_run: Path, tmp_path: Path) -> dict[str, Path]:
    good = finished_run / "best" / "00_reach-v3.npz"
    truncated = tmp_path / "truncated" / "00_reach-v3.npz"
    truncated.parent.mkdir()
    truncated.write_bytes(good.read_bytes()[:2000])
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip file at all" * 10)
    with np.load(good) as data:
        fields = dict(data)
    short = tmp_path / "short" / "00_reach-v3.npz"
    short.parent.mkdir()
    np.savez(short, **{**fields, "params": fields["params"][:-5]})
    renamed = tmp_path / "renamed" / "00_push-v3.npz"
    renamed.parent.mkdir()
    shutil.copy(good, renamed)
    wrong_arch = tmp_path / "arch" / "00_reach-v3.npz"
    wrong_arch.parent.mkdir()
    np.savez(wrong_arch, **{**fields, "architecture": np.array([39, 64, 4])})
    return {"truncated": truncated, "corrupt": corrupt, "short": short, "renamed": renamed, "arch": wrong_arch}


def test_bad_policy_files_are_refused_naming_the_file(finished_run, tmp_path):
    for name, path in bad_files(finished_run, tmp_path).items():
        with pytest.raises(PolicyFileError, match=str(path.name)):
            load_policies(path)
        proc = evaluate(str(path))
        assert proc.returncode == 2, (name, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in proc.stderr, (name, proc.stderr)


def test_files_of_the_earlier_format_load(finished_run, tmp_path):
    with np.load(finished_run / "best" / "00_reach-v3.npz") as data:
        fields = {k: v for k, v in data.items() if k not in ("format_version", "individual_id", "run_id")}
    old = tmp_path / "00_reach-v3.npz"
    np.savez(old, **fields)
    policy = load_policy(old)
    assert policy.format_version == 1 and policy.task == "reach-v3" and policy.run_id == ""
    assert np.array_equal(policy.params, np.asarray(fields["params"], dtype=np.float64))


def test_serve_refuses_a_bad_file_and_starts_nothing(finished_run, tmp_path):
    require_ros()
    path = bad_files(finished_run, tmp_path)["truncated"]
    proc = subprocess.run([PY, "launch_scripts/bringup.py", "--serve", str(path), "--domain-id", "91"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, env=ros_env(91, tmp_path))
    assert proc.returncode == 2 and str(path) in proc.stderr and "serving" not in proc.stdout, proc.stderr
    arm = subprocess.run([PY, "launch_scripts/bringup.py", "--serve", str(finished_run), "--arm", "push-v3",
                          "--domain-id", "91"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env=ros_env(91, tmp_path))
    assert arm.returncode == 2 and "no task 'push-v3' here" in arm.stderr, arm.stderr


def start_serving(procs: Procs, finished_run: Path, domain: int, *extra: str) -> subprocess.Popen:
    log = open(procs.log_dir / "serve.log", "w")
    proc = subprocess.Popen([PY, "launch_scripts/bringup.py", "--serve", str(finished_run), "--domain-id", str(domain),
                             *extra], cwd=ROOT, env=procs.env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    log.close()
    procs.procs["serve"] = proc
    wait_for(lambda: "serving" in procs.log("serve"), 120, "the server", procs)
    return proc


def direct_episodes(finished_run: Path, task: str, n: int, steps: int) -> list[tuple[bool, int, float]]:
    """The arm's first ``n`` drawn goals (its seed 0) run without ROS: the policy on each float32 observation, its
    float32 action, as the served loop sends them."""
    from amfea_ros.envs.metaworld_env import goal_seed, make_env, seed_goal

    policy = next(p for p in load_policies(finished_run).policies if p.task == task).policy()
    env = make_env(task, max_steps=500)
    seed_goal(env, goal_seed(0, task), freeze=True)
    draws = np.random.default_rng(goal_seed(0, task) + 1)
    out = []
    for _ in range(n):
        seed_goal(env, int(draws.integers(2**31)), freeze=True)
        obs, _ = env.reset()
        success, ret, t = False, 0.0, 0
        while t < steps and not success:
            obs, reward, _, _, info = env.step(np.clip(policy(obs.astype(np.float32)), -1, 1).astype(np.float32))
            t, ret, success = t + 1, ret + float(reward), bool(info["success"])
        out.append((success, t, ret))
    return out


def test_served_run_drives_the_arm_as_an_action_from_an_outside_node(finished_run, tmp_path):
    require_ros()
    direct = direct_episodes(finished_run, "reach-v3", 3, 120)
    procs = Procs(ros_env(92, tmp_path), tmp_path / "logs")
    try:
        serve = start_serving(procs, finished_run, 92, "--arm", "reach-v3", "--arm-steps", "120")
        # reach's arm takes the action; the best-effort observation check goes to window-close, which no arm drives
        procs.start("peer", ["tests/ros_probe.py", "peer", "window_close_v3", "3", str(tmp_path / "peer.json"),
                             "150"])
        assert procs.procs["peer"].wait(timeout=200) == 0, procs.log("peer")
        serve.send_signal(signal.SIGINT)
        assert serve.wait(timeout=30) == 130, procs.log("serve")
    finally:
        procs.stop_all()
    out = read_json(tmp_path / "peer.json")
    assert len(out["results"]) == 3
    for r, feedback in zip(out["results"], out["feedback_steps"]):
        assert r["frame"] == "world" and 0 < r["steps"] <= 120
        # one feedback per step, in order (the last few may still be in flight when the result arrives)
        assert feedback == sorted(feedback) and feedback[-1] <= r["steps"] and len(feedback) >= r["steps"] // 2
        assert r["status"] == 4  # STATUS_SUCCEEDED: the episode ran to its end
    assert len({tuple(r["target"]) for r in out["results"]}) == 3, "drawn goals must differ"
    # exactly the episodes a direct loop gives on the same drawn goals (no stale action from the episode before)
    assert [(r["success"], r["steps"]) for r in out["results"]] == [(s, n) for s, n, _ in direct], (out, direct)
    assert [r["return"] for r in out["results"]] == pytest.approx([ret for _, _, ret in direct], rel=1e-9)
    assert out["preempted"]["status"] == 5 and "preempted" in out["preempted"]["message"], out  # STATUS_CANCELED
    assert out["canceled"]["status"] == 5 and out["canceled"]["message"] == "canceled", out
    assert out["topic_goal"] == pytest.approx([0.05, 0.85, 0.2], abs=1e-6)
    assert out["best_effort_answered"], "a best-effort observation publisher got no action"
    width, height, encoding, size = out["rmp_image"]  # the run's final RMP as a picture, for rqt_image_view
    assert encoding == "rgb8" and size == width * height * 3 and width > 200 and height > 200
    drawn = [e for e in out["episodes"] if e["commanded_by"] == "drawn"]
    # the 3 episodes, the preempted one and the canceled one, each published once, numbered in order
    assert len(drawn) == 5 and [e["episode"] for e in drawn] == sorted({e["episode"] for e in drawn})


def test_serve_is_refused_where_an_evolver_is_live(finished_run, tmp_path):
    require_ros()
    procs = Procs(ros_env(93, tmp_path), tmp_path / "logs")
    try:
        procs.node("evolver", "evolver", output_dir=str(tmp_path / "live"), tasks="reach-v3", generations=1000,
                   pop_per_task=4, steps=30)
        wait_for(lambda: READY in procs.log("evolver"), 60, "the evolver", procs)
        proc = subprocess.run([PY, "launch_scripts/bringup.py", "--serve", str(finished_run), "--domain-id", "93"],
                              cwd=ROOT, capture_output=True, text=True, timeout=120, env=procs.env)
    finally:
        procs.stop_all()
    assert proc.returncode == 2 and "evolver is live" in proc.stderr and "--namespace" in proc.stderr, proc.stderr


def ros2(*args: str, env: dict, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run(["ros2", *args], capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.skipif(shutil.which("ros2") is None, reason="the ros2 CLI is not installed (../shared/ros2-tools)")
def test_the_ros2_cli_commands_the_served_arm(finished_run, tmp_path):
    require_ros()
    procs = Procs(ros_env(94, tmp_path), tmp_path / "logs")
    env = {**procs.env, "AMENT_PREFIX_PATH": sys.prefix, "PATH": os.path.dirname(sys.executable) + ":"
           + os.environ.get("PATH", "")}
    try:
        start_serving(procs, finished_run, 94, "--arm", "reach-v3", "--arm-steps", "60")
        def output_with(text, *args):
            out = ros2(*args, env=env).stdout
            return out if text in out else None

        listed = wait_for(lambda: output_with("run_episode", "action", "list", "-t"), 60, "the action", procs)
        assert "/amfea/arm/run_episode [amfea_msgs/action/RunEpisode]" in listed, listed
        info = wait_for(lambda: output_with("/arm_sim", "action", "info", "/amfea/arm/run_episode"), 60,
                        "ros2 action info", procs)
        assert "Action servers: 1" in info, info
        sent = ros2("action", "send_goal", "/amfea/arm/run_episode", "amfea_msgs/action/RunEpisode",
                    "{target: {header: {frame_id: world}, point: {x: 0.0, y: 0.8, z: 0.15}}, max_steps: 40}",
                    "--feedback", env=env, timeout=120)
        assert sent.returncode == 0, sent.stderr
        assert "Feedback:" in sent.stdout and "distance:" in sent.stdout and "Result:" in sent.stdout, sent.stdout
        assert "steps: 40" in sent.stdout or "success: true" in sent.stdout, sent.stdout
        echo = ros2("topic", "echo", "--once", "/amfea/best_policy/reach_v3", "--no-arr", env=env)
        assert "task: reach-v3" in echo.stdout, echo.stdout
        # `pub --once` waits until its writer has matched the arm's reader, publishes one sample and exits 0.1 s
        # later; on a loaded machine the reader can match the writer only after that, and the sample is gone (no
        # heartbeat came to repair it). So publish again, as a user would, until the goal starts an episode.
        def goal_started():
            pub = ros2("topic", "pub", "--once", "--keep-alive", "1", "/amfea/arm/goal",
                       "geometry_msgs/msg/PointStamped",
                       "{header: {frame_id: world}, point: {x: 0.02, y: 0.82, z: 0.12}}", env=env)
            assert pub.returncode == 0, pub.stderr
            return wait_until(lambda: "new goal [0.02, 0.82, 0.12]" in arm_log(procs), 10)

        wait_for(goal_started, 90, "the topic goal to start an episode", procs)
    finally:
        procs.stop_all()
        ros2("daemon", "stop", env=env, timeout=60)  # the verbatim commands spawned the CLI's daemon of domain 94


def arm_log(procs: Procs) -> str:
    """The served arm's log, in the folder bringup --serve names ("logs in <dir>")."""
    match = re.search(r"logs in (\S+)", procs.log("serve"))
    path = Path(match.group(1)) / "arm_sim.log" if match else None
    return path.read_text() if path is not None and path.exists() else ""
