"""The quick start's Makefile: a missing prerequisite is named in one line before anything runs, and the set-up
steps run in the README's order (the CPU torch wheel before the project). CI runs `make test` itself and then
`make demo` with a tiny budget (.ci/run)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


def make(*args: str, venv: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(ROOT), f"VENV={venv}", *args], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("override, named", [("CMAKE=/nonexistent/cmake", "CMake"),
                                             ("CC=/nonexistent/cc", "C compiler"),
                                             ("PYTHON=/nonexistent/python3", "Python 3.11 or 3.12")])
def test_a_missing_prerequisite_is_named_before_anything_runs(tmp_path, override, named):
    venv = tmp_path / "venv"
    proc = make("demo", override, venv=venv)
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.startswith("make: ") and "***" not in line]
    assert len(lines) == 1 and named in lines[0] and "install" in lines[0], proc.stderr
    assert not venv.exists(), "a set-up step ran before the prerequisites were checked"


def test_the_set_up_steps_run_in_the_readme_order(tmp_path):
    venv = tmp_path / "venv"
    proc = make("-n", "test", f"PYTHON={sys.executable}", venv=venv)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    steps = [f"{sys.executable} -m venv {venv}", "pip install -q torch==2.13.0",
             "pip install -q -e '.[torch,ros,test,video]'", "-m amfea_ros.tools.build_interfaces", "-m pytest -q"]
    positions = [out.find(step) for step in steps]
    assert -1 not in positions and positions == sorted(positions), out


def test_a_done_step_is_not_redone(tmp_path):
    """With every stamp newer than what it depends on, `make -n demo` runs bringup and nothing else."""
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").symlink_to(sys.executable)
    stamps = venv / ".stamps"
    stamps.mkdir()
    for name in ("torch", "project", "interfaces"):
        (stamps / name).touch()
    proc = make("-n", "demo", venv=venv)
    assert proc.returncode == 0, proc.stderr
    commands = [line for line in proc.stdout.splitlines() if line.strip() and not line.startswith("make")]
    assert commands == [f"{venv}/bin/python launch_scripts/bringup.py "], proc.stdout
