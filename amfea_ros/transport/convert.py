"""Message <-> numpy conversion without the per-element path (``array.array`` in, ``np.frombuffer`` out)."""

from __future__ import annotations

import array

import numpy as np

TYPECODES = {np.float32: "f", np.float64: "d", np.uint32: "I", np.uint64: "Q", np.int64: "q"}


def to_field(values, dtype: type) -> array.array:
    """A sequence field value: ``array.array`` built from the bytes of a contiguous numpy array (one copy)."""
    arr = np.ascontiguousarray(values, dtype=dtype)
    out = array.array(TYPECODES[dtype])
    out.frombytes(memoryview(arr.reshape(-1)).cast("B"))
    return out


def flat_field(size: int, dtype: type) -> array.array:
    """A sequence field value of ``size`` zeros, to be filled in place through ``from_field`` (a writable view):
    a large array is built once, where it goes, instead of being concatenated and then copied into the field."""
    return array.array(TYPECODES[dtype], bytes(size * np.dtype(dtype).itemsize))


def from_field(field, dtype: type) -> np.ndarray:
    """A numpy view of a sequence field (``array.array``: writable, for :func:`flat_field`) or a copy of a list."""
    if isinstance(field, array.array):
        return np.frombuffer(field, dtype=dtype) if len(field) else np.zeros(0, dtype=dtype)
    return np.asarray(field, dtype=dtype)
