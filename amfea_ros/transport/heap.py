"""Freed heap memory kept for the next message, instead of handed back to the kernel and faulted in again.

A node takes messages of megabytes (a lease carries its individuals' networks) many times a generation, and taking
one allocates buffers of its size (the deserialised sample, the Python message's arrays) that are freed once its
callback is done. With glibc's default thresholds those freed pages go back to the kernel, and the next message's
buffers are faulted in again, a minor page fault per 4 KiB page: measured (``benchmarks/lease_receive.py``), about
three times a message's size in fresh pages for each message taken, most of what taking it cost. With the two
thresholds below, glibc serves allocations up to :data:`MMAP_THRESHOLD` from its heaps and hands freed memory back
only beyond :data:`TRIM_THRESHOLD`, so the next message reuses the last one's pages. The price is memory that stays
with the process once a burst of messages is over.
"""

from __future__ import annotations

import ctypes

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameters (malloc.h)."""

MMAP_THRESHOLD = 32 << 20
"""Allocations up to 32 MiB come from the heap, not from a mapping of their own: the cap of the threshold glibc raises
by itself, half of a thread arena's heap (and the largest value glibc before 2.35 accepts). A larger message's
buffers are mapped and unmapped as before."""
TRIM_THRESHOLD = 256 << 20
"""Freed memory at the top of the main heap is handed back to the kernel only beyond 256 MiB."""


def retain_freed_memory() -> bool:
    """Set both thresholds for this process (before its DDS participant exists: they apply to allocations from then
    on). False, and nothing changed, where the C library has no ``mallopt`` or refuses the values (not glibc)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):  # (TypeError: Windows, where CDLL needs a name)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
