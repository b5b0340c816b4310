"""The Fast DDS profiles the package names exist, parse, and take effect in a started ROS process."""

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from ros_helpers import Procs, require_ros, wait_for

from amfea_ros.orchestration.processes import ros_environment
from amfea_ros.transport.profiles import DEFAULT_PROFILE, PROFILES, SHM_PROFILE

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
PARTICIPANT = """
import sys, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("profile_probe")
node.create_publisher(String, "profile_probe", 10)
print("probe ready", flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.25)
"""


@pytest.mark.parametrize("profile", PROFILES, ids=lambda p: p.name)
def test_profile_exists_and_sets_the_writer_heartbeat(profile: Path):
    assert profile.is_file(), f"{profile} is named by amfea_ros.transport.profiles but missing"
    period = ET.parse(profile).getroot().find("p:data_writer/p:times/p:heartbeatPeriod", NS)
    assert period is not None, f"{profile}: no default writer heartbeat"
    assert (int(period.find("p:sec", NS).text), int(period.find("p:nanosec", NS).text)) == (0, 100_000_000)


def test_every_child_environment_names_an_existing_profile(tmp_path):
    for shm in (False, True):
        env = ros_environment(30, "LOCALHOST", tmp_path, shm=shm, base={})
        assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).is_file()


def _shm_segments(pid: int) -> dict[str, int]:
    """Fast DDS shared-memory segments the process maps, by path, with their sizes."""
    segments = {}
    for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
        path = line.split(maxsplit=5)[-1] if len(line.split()) >= 6 else ""
        if path.startswith("/dev/shm/fastrtps_") and "_el" not in path and os.path.exists(path):
            segments[path] = os.stat(path).st_size
    return segments


@pytest.mark.parametrize("shm", [False, True], ids=["default", "shm"])
def test_started_participant_loads_the_profile(tmp_path, shm):
    """The process reads the profile without a parser error; with the SHM profile it maps its 100 MB segment (the
    default profile keeps Fast DDS's built-in, smaller one)."""
    require_ros()
    env = ros_environment(31 + shm, "LOCALHOST", tmp_path / "ros_log", shm=shm)
    procs = Procs(env, tmp_path / "logs")
    try:
        proc = procs.start("probe", ["-c", PARTICIPANT])
        wait_for(lambda: "probe ready" in procs.log("probe"), 60, "the probe participant", procs)
        segments = wait_for(lambda: _shm_segments(proc.pid), 20, "a mapped shared-memory segment", procs)
        assert "XMLPARSER Error" not in procs.log("probe"), procs.log("probe")
        largest = max(segments.values())
        if shm:
            assert largest >= 100 * 1024 * 1024, segments
        else:
            assert largest < 100 * 1024 * 1024, segments
        assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(SHM_PROFILE if shm else DEFAULT_PROFILE)
    finally:
        procs.stop_all()
