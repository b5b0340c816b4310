"""Freed heap memory kept for reuse (amfea_ros.transport.heap): set by every node before its DDS participant, and a
lease received through Fast DDS, as an evaluator receives one, without faulting fresh pages in for each message."""

import os
import platform
import subprocess
import sys

import pytest
from ros_helpers import require_ros

from amfea_ros.nodes import common

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")
TUNED = [name for name in os.environ if name.startswith("MALLOC_") or name in ("GLIBC_TUNABLES", "LD_PRELOAD")]


def test_glibc_takes_both_thresholds():
    out = subprocess.run([sys.executable, "-c", "from amfea_ros.transport.heap import retain_freed_memory as r; "
                          "print(r())"], capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() == "True"


def test_a_node_keeps_its_freed_memory_from_before_its_participant(monkeypatch):
    """run_node sets the thresholds before rclpy.init (whose participant allocates from then on)."""
    calls = []

    def init(**_):
        calls.append("rclpy.init")
        raise RuntimeError("stopped after rclpy.init")

    monkeypatch.setattr(common, "STOP", common.STOP)  # (restored after the test: run_node sets it)
    monkeypatch.setattr(common, "Stopper", lambda: None)  # (no signal handlers in the test process)
    monkeypatch.setattr(common, "isolation_defaults", lambda: ("0", "LOCALHOST"))
    monkeypatch.setattr(common, "retain_freed_memory", lambda: calls.append("retain_freed_memory"))
    monkeypatch.setattr(common.rclpy, "init", init)
    with pytest.raises(RuntimeError, match="stopped after rclpy.init"):
        common.run_node(lambda: None, ["node"])
    assert calls == ["retain_freed_memory", "rclpy.init"]


@pytest.mark.skipif(bool(TUNED), reason=f"the allocator is tuned in the environment: {TUNED}")
def test_a_lease_received_over_fast_dds_faults_no_fresh_pages_in(tmp_path):
    """Two processes (benchmarks/lease_receive.py): 3.4 MB GenotypeBatch messages with the work QoS; the subscriber's
    minor page faults per message, from its fifth message on, with glibc's default and with the memory kept."""
    require_ros()
    from benchmarks.lease_receive import measure

    runs = {retain: measure(retain, 12, 3.4, 4, 133, str(tmp_path)) for retain in (False, True)}
    pages = 3.4e6 / 4096
    assert runs[False]["faults_per_message"] > pages / 2, runs  # the cost this removes, still there by default
    assert runs[True]["retained"] is True
    # kept: most messages fault nothing (under CI's load one message of the eight once faulted its pages in, 104 a
    # message on average against 2,153 by default), so under a quarter of a message's pages a message
    assert runs[True]["faults_per_message"] < pages / 4, runs
