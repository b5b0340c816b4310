"""bringup's progress lines: the ETA comes from the generations after the initial one."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_bringup():
    spec = importlib.util.spec_from_file_location("bringup", ROOT / "launch_scripts" / "bringup.py")
    bringup = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bringup)
    return bringup


def test_eta_leaves_out_generation_0_which_carries_the_start_up(tmp_path, capsys, monkeypatch):
    bringup = load_bringup()
    clock = [0.0]
    monkeypatch.setattr(bringup.time, "monotonic", lambda: clock[0])
    log = tmp_path / "run_log.jsonl"

    def write(*generations):
        with log.open("a") as f:
            for g in generations:
                f.write(json.dumps({"generation": g, "env_steps": 1000, "eval_time": 1.0,
                                    "best_success": [1.0, 0.0]}) + "\n")

    progress = bringup.Progress(log, generations=10, started=0.0)
    clock[0] = 120.0  # the start-up and generation 0 took two minutes
    write(0)
    progress.show()
    clock[0] = 130.0  # then 5 s per generation
    write(1, 2)
    progress.show()
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3 and "ETA   ..." in lines[0] and "gen    0/10" in lines[0], lines
    assert "ETA   0.7 min" in lines[2], lines  # (130 - 120) / 2 generations x 8 left = 40 s (from the start: 5.8 min)
    assert "training success 1/2" in lines[2]
