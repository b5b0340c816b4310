"""Nothing a run makes is lost (the runner, real processes, real files): a folder per run, refusals before anything
is written, resume from the folder alone, policies on disk as they improve, kill -9 at random moments."""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from amfea_ros.core import load_engine
from amfea_ros.orchestration.policyfile import POLICY_FORMAT, load_policies
from amfea_ros.runlog import DEPLOYMENT_KEYS, read_records

ROOT = Path(__file__).resolve().parents[1]

TINY = ["--tasks", "reach-v3,window-close-v3", "--pop-per-task", "4", "--steps", "30", "--held-out-episodes", "1",
        "--held-out-every", "0", "--workers", "1"]


def runner(*args: str, cwd: Path, check: bool = False, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "amfea_ros.runner", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)}, **kw)
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def fingerprint(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` by its content hash (the lock file aside: it records who holds it)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".lock"}


def strip(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in DEPLOYMENT_KEYS} for r in records]


def test_each_default_run_gets_its_own_folder_and_leaves_the_last_one_unchanged(tmp_path):
    old_latest = tmp_path / "runs" / "latest"  # an earlier version's run folder of that name stays as it is
    old_latest.mkdir(parents=True)
    (old_latest / "run_log.jsonl").write_text('{"generation": 0}\n')
    runner(*TINY, "--generations", "1", cwd=tmp_path, check=True)
    first = [p for p in (tmp_path / "runs").iterdir() if p.name != "latest"]
    assert len(first) == 1 and "reach-v3+1_s0" in first[0].name
    before = fingerprint(first[0])
    proc = runner(*TINY, "--generations", "1", "--seed", "3", cwd=tmp_path, check=True)
    folders = sorted(p for p in (tmp_path / "runs").iterdir() if p.name != "latest")
    assert len(folders) == 2
    assert fingerprint(first[0]) == before, "the second run changed the first run's folder"
    second = next(p for p in folders if p != first[0])
    assert second.name.endswith("_s3") and f"run folder: {second}" in proc.stdout
    assert json.loads(proc.stdout[proc.stdout.index("{"):])["output_dir"] == str(second)
    assert old_latest.is_dir() and not old_latest.is_symlink()
    assert (old_latest / "run_log.jsonl").read_text() == '{"generation": 0}\n'


def test_latest_points_to_the_newest_run(tmp_path):
    for seed in (0, 1):
        preset = ["--preset", "reference"] if seed else []
        runner(*preset, *TINY, "--generations", "0", "--seed", str(seed), cwd=tmp_path, check=True)
    latest = tmp_path / "runs" / "latest"
    assert latest.is_symlink() and latest.resolve().name.endswith("_s1")
    config = json.loads((latest / "config.json").read_text())
    assert config["run"]["preset"] == "reference"  # what it was started from, recorded
    for name in ("config.json", "summary.json"):  # paths relative to the run folder: a folder can be moved, shared
        assert str(tmp_path) not in (latest / name).read_text(), name
    assert json.loads((latest / "summary.json").read_text())["best_policies"] == "best"
    first = next(p for p in (tmp_path / "runs").iterdir() if p.name.endswith("_s0"))
    assert json.loads((first / "config.json").read_text())["run"]["preset"] == "demo"
    produced = config["identity"]["produced_by"][0]
    assert produced["metaworld"] == "3.1.1" and produced["mujoco"] and produced["python"] and produced["amfea_ros"]


def test_a_folder_that_holds_a_run_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "run"
    runner(*TINY, "--generations", "1", "--output-dir", str(out), cwd=tmp_path, check=True)
    before = fingerprint(out)
    proc = runner(*TINY, "--generations", "1", "--output-dir", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--resume" in lines[0] and "--overwrite" in lines[0], proc.stderr
    assert fingerprint(out) == before
    runner(*TINY, "--generations", "2", "--seed", "4", "--output-dir", str(out), "--overwrite", cwd=tmp_path,
           check=True)
    config = json.loads((out / "config.json").read_text())
    assert config["run"]["seed"] == 4 and [r["generation"] for r in read_records(out / "run_log.jsonl")] == [0, 1, 2]


def test_resume_takes_the_recorded_settings_and_refuses_a_disagreement_before_writing(tmp_path):
    out = tmp_path / "run"
    runner(*TINY, "--generations", "2", "--seed", "7", "--goals", "random", "--episodes", "2", "--output-dir",
           str(out), cwd=tmp_path, check=True)
    before = fingerprint(out)
    for flag, value, recorded in (("--steps", "31", "30"), ("--seed", "0", "7"), ("--goals", "fixed", "'random'"),
                                  ("--activation", "tanh", "'relu_linear'"), ("--early-success-bonus", "1", "0.0")):
        proc = runner("--resume", "--output-dir", str(out), flag, value, cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr
        name = flag[2:].replace("-", "_")
        assert f"{name}: recorded {recorded}" in proc.stderr, proc.stderr
        assert fingerprint(out) == before
    proc = runner("--resume", "--output-dir", str(out), "--generations", "4", "--workers", "1", cwd=tmp_path,
                  check=True)
    records = read_records(out / "run_log.jsonl")
    assert [r["generation"] for r in records] == [0, 1, 2, 3, 4]
    config = json.loads((out / "config.json").read_text())
    assert config["run"]["seed"] == 7 and config["evaluation"]["goals"] == "random"
    assert config["evaluation"]["steps"] == 30 and config["algorithm"]["generations"] == 4
    assert config["identity"]["starts"] == 2 and len(config["identity"]["produced_by"]) == 2
    # the same run as one uninterrupted start (but the extended run's held-out evaluation at its first end)
    whole = tmp_path / "whole"
    runner(*TINY, "--generations", "4", "--seed", "7", "--goals", "random", "--episodes", "2", "--output-dir",
           str(whole), cwd=tmp_path, check=True)
    assert "held_out_success" in records[2]

    def evolution(rs):
        return [{k: v for k, v in r.items() if not k.startswith("held_out")} for r in strip(rs)]

    assert evolution(records) == evolution(read_records(whole / "run_log.jsonl"))
    assert records[-1]["held_out_success"] == read_records(whole / "run_log.jsonl")[-1]["held_out_success"]


def test_a_folder_in_use_is_refused(tmp_path):
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-m", "amfea_ros.runner", *TINY, "--generations", "1000000",
                              "--output-dir", str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + 120
        while not read_records(out / "run_log.jsonl") and time.monotonic() < deadline:
            time.sleep(0.1)
        for extra in ((), ("--resume",), ("--overwrite",)):
            proc = runner(*TINY, "--generations", "500", "--output-dir", str(out), *extra, cwd=tmp_path)
            assert proc.returncode == 2 and "is in use" in proc.stderr and f"pid {first.pid}" in proc.stderr, \
                proc.stderr
    finally:
        first.send_signal(signal.SIGINT)
        assert first.wait(timeout=60) == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["stopped"] == "interrupted"
    assert summary["generations"] >= 0 and summary["held_out_success"] is None


def test_unwritable_folders_are_refused_at_the_start_and_a_failed_write_stops_the_run_cleanly(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for out in (a_file, a_file / "below"):
        proc = runner(*TINY, "--generations", "1", "--output-dir", str(out), cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr, \
            proc.stderr
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "amfea_ros.runner", *TINY, "--generations", "500",
                            "--checkpoint-every", "1", "--output-dir", str(out)], cwd=tmp_path,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
    deadline = time.monotonic() + 120
    while len(read_records(out / "run_log.jsonl")) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    best = out / "best"
    best.rename(out / "best.moved")  # every later write of a policy fails: a folder replaced by a file
    best.write_text("not a folder")
    _, err = run.communicate(timeout=120)
    assert run.returncode == 1 and "error:" in err and "last checkpoint is intact" in err, err
    engine = load_engine(out / "checkpoint")
    assert engine.generation >= 2
    assert all(json.loads(line) for line in (out / "run_log.jsonl").read_text().splitlines())


def check_loadable(out: Path) -> int:
    """Every file of the folder loads; returns the generations in the log."""
    json.loads((out / "config.json").read_text())
    records = read_records(out / "run_log.jsonl")
    assert [r["generation"] for r in records] == list(range(len(records)))
    if (out / "checkpoint.npz").exists():
        engine = load_engine(out / "checkpoint")
        assert engine.generation <= max(len(records) - 1, 0) or engine.population is None
    if (out / "best").exists() and any((out / "best").glob("*.npz")):
        served = load_policies(out)  # every policy file loads and passes the server's checks
        assert all(p.format_version == POLICY_FORMAT for p in served.policies)
    if (out / "summary.json").exists():
        json.loads((out / "summary.json").read_text())
    return len(records)


def test_kill_9_at_random_moments_then_resume_gives_the_uninterrupted_run(tmp_path):
    settings = [*TINY, "--generations", "200", "--seed", "2", "--checkpoint-every", "1"]
    whole = tmp_path / "whole"
    runner(*settings, "--output-dir", str(whole), cwd=tmp_path, check=True)
    out = tmp_path / "killed"
    rng = random.Random(11)
    kills = 0
    out_done = False
    for _ in range(40):
        if kills == 10:
            break
        # the folder alone once it records the run (a kill may land before it does)
        args = ["--resume", "--output-dir", str(out)] if (out / "config.json").exists() else \
            [*settings, "--output-dir", str(out)]
        proc = subprocess.Popen([sys.executable, "-m", "amfea_ros.runner", *args], cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        time.sleep(rng.uniform(0.5, 3.0))  # start-up, evaluations, checkpoint and policy writes alike
        if proc.poll() is None:
            proc.kill()
            kills += 1
        proc.wait()
        if (out / "config.json").exists():
            check_loadable(out)
        summary = out / "summary.json"
        if summary.exists() and json.loads(summary.read_text()).get("complete"):
            out_done = True
            break
    assert kills == 10, f"only {kills} kills landed before the run completed"
    if not out_done:
        runner("--resume", "--output-dir", str(out), cwd=tmp_path, check=True)
    check_loadable(out)
    assert strip(read_records(out / "run_log.jsonl")) == strip(read_records(whole / "run_log.jsonl"))
    assert json.loads((out / "summary.json").read_text())["complete"] is True
    for path in (whole / "best").glob("*.npz"):
        with np.load(path) as a, np.load(out / "best" / path.name) as b:
            np.testing.assert_array_equal(a["params"], b["params"])


@pytest.mark.parametrize("cuts", [["add_validation"], ["add_held_out"], ["add_validation", "add_held_out"]])
def test_a_stop_during_the_final_evaluations_loses_nothing_and_a_resume_does_them(tmp_path, monkeypatch, cuts):
    # each start but the last is stopped (Ctrl-C) in one of the final evaluations, once its episodes are in
    from amfea_ros import runner as runner_module
    from amfea_ros.orchestration import jobs
    from amfea_ros.settings import Settings

    flat = dict(tasks="reach-v3,window-close-v3", pop_per_task=4, generations=3, steps=30, workers=0,
                held_out_episodes=2, held_out_every=0, validation_candidates=2, validation_episodes=1)
    whole = runner_module.run(Settings.from_flat(dict(flat, output_dir=str(tmp_path / "whole"))))
    out = tmp_path / "cut"
    for start, cut in enumerate(cuts):
        real = getattr(jobs, cut)

        def stop_at_the_end(record, engine, *args, real=real):
            if engine.done:
                raise KeyboardInterrupt
            return real(record, engine, *args)

        monkeypatch.setattr(jobs, cut, stop_at_the_end)
        settings = dict(flat, output_dir=str(out)) if start == 0 else dict(output_dir=str(out), resume=True)
        with pytest.raises(KeyboardInterrupt):
            runner_module.run(Settings.from_flat(settings), given=frozenset(settings))
        monkeypatch.setattr(jobs, cut, real)
        assert json.loads((out / "summary.json").read_text())["complete"] is False
        records = read_records(out / "run_log.jsonl")
        assert [r["generation"] for r in records] == [0, 1, 2, 3] and "held_out_success" not in records[-1]
        assert ("validation_rank" in records[-1]) == (cut == "add_held_out")

    resumed = runner_module.run(Settings.from_flat(dict(output_dir=str(out), resume=True)),
                                given=frozenset({"output_dir", "resume"}))
    assert resumed["complete"] is True and resumed["starts"] == len(cuts) + 1
    assert strip(read_records(out / "run_log.jsonl")) == strip(read_records(tmp_path / "whole" / "run_log.jsonl"))
    for key in ("held_out_success_per_task", "env_steps_total", "training_success", "validation_rank"):
        assert resumed[key] == whole[key], key
    for path in (tmp_path / "whole" / "best").glob("*.npz"):
        with np.load(path) as a, np.load(out / "best" / path.name) as b:
            assert a["individual_id"] == b["individual_id"]
