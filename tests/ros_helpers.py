"""Process management for the ROS tests: own domain per test, localhost discovery, temp log dir, stop by PID."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def require_ros():
    pytest.importorskip("rclpy")
    from amfea_ros.transport.interfaces import available

    if not available():
        pytest.skip("amfea_msgs not built (python -m amfea_ros.transport.interfaces)")


def ros_env(domain_id: int, tmp_path: Path) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "ros_log"), PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


class Procs:
    """Started processes, each stopped by its own PID at the end of the test."""

    def __init__(self, env: dict, log_dir: Path) -> None:
        self.env, self.log_dir, self.procs = env, log_dir, {}
        log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")
        proc = subprocess.Popen([PY, *args], cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def node(self, name: str, module: str, **params) -> subprocess.Popen:
        args = ["-m", f"amfea_ros.nodes.{module}", "--ros-args"]
        for k, v in params.items():
            v = "true" if v is True else "false" if v is False else repr(v) if isinstance(v, float) else v
            args += ["-p", f"{k}:={v}"]
        return self.start(name, args)

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text()

    def stop_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def wait_for(predicate, timeout: float, what: str, procs: Procs | None = None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    logs = "" if procs is None else "\n".join(f"--- {n}\n{procs.log(n)[-2000:]}" for n in procs.procs)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}\n{logs}")


def log_generations(path: Path) -> int:
    from amfea_ros.runlog import read_records

    return len(read_records(path))


def read_json(path: Path):
    return json.loads(path.read_text()) if path.exists() else None
