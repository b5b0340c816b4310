"""benchmarks/run_profile.py over real runs: a tiny runner run (2 tasks, generations 0 to 2 of 20-step episodes, one
worker process, a one-episode held-out evaluation) profiled from its command and again from its folder, and a tiny
bringup run (the ROS suite) from its command. The phases fill the wall time without exceeding it, and the episodes'
core-seconds are there, within what the workers could have stepped."""

import json

import pytest

from benchmarks import run_profile
from benchmarks.report import run_profile as markdown

TINY = ["--tasks", "reach-v3,push-v3", "--pop-per-task", "2", "--generations", "2", "--steps", "20",
        "--held-out-episodes", "1", "--seed", "0"]


def phases(profile: dict) -> dict:
    return {p["phase"]: p for p in profile["phases"]}


def assert_fills_its_wall_time(profile: dict, workers: int) -> None:
    wall, by = profile["wall_s"], phases(profile)
    measured = {name: p["wall_s"] for name, p in by.items() if p["wall_s"] is not None}
    assert sum(measured.values()) == pytest.approx(wall, abs=1e-6)
    assert all(seconds >= -0.01 for seconds in measured.values()), measured  # "other" too: nothing counted twice
    assert measured["start-up"] > 0 and measured["training episodes"] > 0 and measured["held-out episodes"] > 0
    assert measured["breeding and tell"] > 0 and measured["writing"] > 0
    assert 0 < profile["episode_core_s"] <= wall * workers
    assert 0 < by["held-out episodes"]["episode_core_s"] < profile["episode_core_s"]
    assert profile["stepping_share"] == pytest.approx(profile["episode_core_s"] / (wall * profile["cores"]))
    assert "Episode time over wall time × cores: **" in markdown({"machine": "m", "loadavg": None, **profile})


def test_a_runner_run_is_split_into_phases_that_fill_its_wall_time(tmp_path):
    out = tmp_path / "run"
    command = ["python", "-m", "amfea_ros.runner", *TINY, "--workers", "1", "--output-dir", str(out)]
    assert run_profile.main(["--json", str(tmp_path / "profile.json"), "--", *command]) == 0
    profile = json.loads((tmp_path / "profile.json").read_text())
    assert profile["path"] == "runner" and profile["measured"] == "command"
    assert phases(profile)["transport"]["wall_s"] is None and phases(profile)["figures"]["wall_s"] is None
    assert_fills_its_wall_time(profile, workers=1)
    marks = profile["marks_s"]
    assert 0 < marks["loop started"] < marks["last record"] <= marks["summary written"] <= marks["end"]

    # the same folder from what it recorded: from the runner's own start to its last file, inside the command's span
    assert run_profile.main(["--run-dir", str(out), "--json", str(tmp_path / "folder.json")]) == 0
    folder = json.loads((tmp_path / "folder.json").read_text())
    assert folder["measured"] == "folder" and folder["wall_s"] <= profile["wall_s"]
    assert folder["episode_core_s"] == profile["episode_core_s"]
    assert_fills_its_wall_time(folder, workers=1)


def test_a_bringup_run_is_split_into_phases_with_its_transport_and_figures(tmp_path):
    from ros_helpers import require_ros

    require_ros()
    command = ["python", "launch_scripts/bringup.py", *TINY, "--domain-id", "77", "--quiet", "--output-dir",
               str(tmp_path / "run")]
    assert run_profile.main(["--json", str(tmp_path / "profile.json"), "--", *command]) == 0
    profile = json.loads((tmp_path / "profile.json").read_text())
    assert profile["path"] == "bringup"
    assert phases(profile)["transport"]["wall_s"] > 0 and phases(profile)["figures"]["wall_s"] > 0
    assert_fills_its_wall_time(profile, workers=profile["cores"])  # one evaluator, a worker per core
    marks = profile["marks_s"]
    assert marks["summary written"] < marks["evolver exited"] <= marks["nodes stopped"] < marks["end"]
    assert set(profile["node_cpu_s"]) >= {"evolver", "evaluator", "recorder"}
