"""Process management for the ROS tests: own domain per test, localhost discovery, temp log dir, stop by PID."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amfea_ros.orchestration.processes import Children, ros_environment

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def require_ros():
    pytest.importorskip("rclpy")
    from amfea_ros.transport.messages import available

    if not available():
        pytest.skip("amfea_msgs not built (python -m amfea_ros.tools.build_interfaces)")


def ros_env(domain_id: int, tmp_path: Path) -> dict:
    """The test's own domain, localhost discovery, ROS logs in its temp dir, and a run key every node of the test's
    graph holds (AMFEA_KEY_FILE)."""
    from amfea_ros.orchestration import auth

    tmp_path.mkdir(parents=True, exist_ok=True)
    key = auth.create_key(tmp_path / "test_run.key")
    return {**ros_environment(domain_id, "LOCALHOST", tmp_path / "ros_log"), auth.KEY_ENV: str(key)}


class Procs(Children):
    """The library's child processes, started from the repository root with this interpreter; each is stopped by
    its own PID at the end of the test."""

    def start(self, name: str, args: list[str], *, env: dict | None = None) -> subprocess.Popen:
        return super().start(name, [PY, *args], cwd=ROOT, env=env)

    def node(self, name: str, module: str, *, env: dict | None = None, **params) -> subprocess.Popen:
        args = ["-m", f"amfea_ros.nodes.{module}", "--ros-args"]
        for k, v in params.items():
            v = "true" if v is True else "false" if v is False else repr(v) if isinstance(v, float) else v
            args += ["-p", f"{k}:={v}"]
        return self.start(name, args, env=env)

    def stop_all(self) -> None:
        self.stop(grace_s=10.0)


def wait_until(predicate, timeout: float):
    """The predicate's first true value before the deadline, else None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    return None


def wait_for(predicate, timeout: float, what: str, procs: Procs | None = None):
    value = wait_until(predicate, timeout)
    if value:
        return value
    logs = "" if procs is None else "\n".join(f"--- {n}\n{procs.log(n)[-2000:]}" for n in procs.procs)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}\n{logs}")


def log_generations(path: Path) -> int:
    from amfea_ros.runlog import read_records

    return len(read_records(path))


def read_json(path: Path):
    return json.loads(path.read_text()) if path.exists() else None
