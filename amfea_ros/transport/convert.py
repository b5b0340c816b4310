"""Message <-> numpy conversion without the per-element path (``array.array`` in, ``np.frombuffer`` out)."""

from __future__ import annotations

import array

import numpy as np

TYPECODES = {np.float32: "f", np.float64: "d", np.uint32: "I", np.uint64: "Q", np.int64: "q"}


def to_field(values, dtype: type) -> array.array:
    """A sequence field value: ``array.array`` built from the bytes of a contiguous numpy array."""
    arr = np.ascontiguousarray(values, dtype=dtype)
    out = array.array(TYPECODES[dtype])
    out.frombytes(arr.tobytes())
    return out


def from_field(field, dtype: type) -> np.ndarray:
    """A read-only numpy view of a sequence field (``array.array``) or a copy of a list."""
    if isinstance(field, array.array):
        return np.frombuffer(field, dtype=dtype) if len(field) else np.zeros(0, dtype=dtype)
    return np.asarray(field, dtype=dtype)
