"""The layer-wise transfer tensor RMP (K x K x phi_sh) of Sections IV-B and IV-C."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def valid_layers(depths: Sequence[int], shared_layers: int) -> np.ndarray:
    """``valid[k, k', l]``: both task k and task k' have a layer l (0-based), i.e. ``l < min(phi_k, phi_k')``."""
    d = np.asarray(depths)
    layer = np.arange(shared_layers)
    return (layer[None, None, :] < np.minimum(d[:, None], d[None, :])[:, :, None]).copy()


def initial_rmp(depths: Sequence[int], shared_layers: int, off_diagonal: float) -> np.ndarray:
    """Algorithm 1 line 6: ``off_diagonal`` between different tasks, 1 on the diagonal, 0 beyond either depth."""
    k = len(depths)
    rmp = np.full((k, k, shared_layers), float(off_diagonal))
    rmp[np.arange(k), np.arange(k), :] = 1.0
    rmp[~valid_layers(depths, shared_layers)] = 0.0
    return rmp


def update_rmp(
    rmp: np.ndarray,
    improved: np.ndarray,
    worsened: np.ndarray,
    valid: np.ndarray,
    *,
    alpha: float,
    beta: float,
    rmp_min: float,
    rmp_max: float,
) -> np.ndarray:
    """Eq. (5) on every off-diagonal valid entry, the ``symmetric`` form; returns a new tensor.

    ``improved[k, k', l]`` / ``worsened[k, k', l]`` count offspring of task k whose mate was of task k' and that came
    out better / worse than their reference parent when layer l was crossed. A pair is unordered, so entry
    ``(k, k')`` and entry ``(k', k)`` share one counter ``C[k, k'] + C[k', k]`` and the tensor stays symmetric.
    The diagonal (1) and the entries beyond a task's depth (0) are never updated.
    """
    c_plus = improved + np.swapaxes(improved, 0, 1)
    c_minus = worsened + np.swapaxes(worsened, 0, 1)
    updated = np.clip(rmp - alpha * c_minus + beta * c_plus, rmp_min, rmp_max)
    k = rmp.shape[0]
    adaptive = valid & ~np.eye(k, dtype=bool)[:, :, None]
    return np.where(adaptive, updated, rmp)


RMP_UPDATES = ("symmetric", "reference")


def update_rmp_reference(
    rmp: np.ndarray,
    helped: np.ndarray,
    helping: np.ndarray,
    masks: np.ndarray,
    better: np.ndarray,
    valid: np.ndarray,
    *,
    alpha: float,
    beta: float,
    rmp_min: float,
    rmp_max: float,
) -> np.ndarray:
    """Eq. (5) as the authors' code applies it (``rmp_update="reference"``); returns a new tensor.

    Child by child, in order: a crossed child of task ``helped[i]`` whose mate was of task ``helping[i]`` moves the
    directional entry ``rmp[helped, helping, l]`` of every layer l it crossed (``masks[i]``) up by ``beta`` when it
    is better than its reference parent (``better[i]``) and down by ``alpha`` otherwise (a tie counts as a
    failure), and the entry's valid layers are clipped to ``[rmp_min, rmp_max]`` after each child. The tensor
    is not kept symmetric. The diagonal and the entries beyond a task's depth are never updated.
    """
    out = np.array(rmp, dtype=np.float64)
    adaptive = valid & ~np.eye(rmp.shape[0], dtype=bool)[:, :, None]
    for a, b, mask, up in zip(helped.tolist(), helping.tolist(), masks, better.tolist()):
        if a == b:
            continue
        layers = mask & adaptive[a, b]
        entry = out[a, b]
        entry[layers] += beta if up else -alpha
        keep = adaptive[a, b]
        entry[keep] = np.clip(entry[keep], rmp_min, rmp_max)
    return out
