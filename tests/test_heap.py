"""Freed heap memory kept for reuse (amfea_ros.transport.heap): a lease received through Fast DDS, as an evaluator
receives one, without a page fault for each of its pages."""

import platform

import pytest
from ros_helpers import require_ros

from amfea_ros.transport.heap import retain_freed_memory

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")


def test_freed_memory_is_kept_on_glibc():
    assert retain_freed_memory() is True


def test_a_lease_received_over_fast_dds_costs_no_page_fault_a_page(tmp_path):
    """Two processes (benchmarks/lease_receive.py): 3.4 MB GenotypeBatch messages with the work QoS; the subscriber's
    minor page faults per message, from its fifth message on, with glibc's default and with the memory kept."""
    require_ros()
    from benchmarks.lease_receive import measure

    runs = {retain: measure(retain, 12, 3.4, 4, 133, str(tmp_path)) for retain in (False, True)}
    pages = 3.4e6 / 4096
    assert runs[False]["faults_per_message"] > pages / 2, runs  # the cost this removes, still there by default
    assert runs[True]["retained"] is True
    assert runs[True]["faults_per_message"] < pages / 20, runs
