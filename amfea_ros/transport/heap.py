"""Freed heap memory kept for the next message, instead of handed back to the kernel and faulted in again.

A node receives and builds messages of megabytes (a lease carries its individuals' networks) many times a
generation. Fast DDS reassembles each received sample into a buffer on one of its threads and the buffer is freed
on another; glibc then trims the thread arena's top and hands those pages back, so the next sample's buffer is
faulted in again page by page, a minor page fault per 4 KiB. Measured (``benchmarks/lease_receive.py``), that is
most of what receiving a lease costs. With the two thresholds below, glibc keeps up to :data:`TRIM_THRESHOLD` of
freed memory at the top of each arena and serves allocations up to :data:`MMAP_THRESHOLD` from the heap, so a
buffer's pages are reused. What it costs is memory that stays with the process once a burst of messages is over.
"""

from __future__ import annotations

import ctypes

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameters (malloc.h)."""

MMAP_THRESHOLD = 32 << 20
"""Allocations up to this size come from the heap, not from a mapping of their own (glibc's largest value on a
64-bit system); a larger one is mapped and unmapped as before."""
TRIM_THRESHOLD = 256 << 20
"""Freed memory at an arena's top is handed back only beyond this."""


def retain_freed_memory() -> bool:
    """Set both thresholds for this process (before its DDS participant exists: it applies to allocations from then
    on). False, and nothing changed, where the C library has no ``mallopt`` or refuses the values (not glibc)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
