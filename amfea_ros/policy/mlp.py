"""The policy MLP evaluated in rollouts: dense layers, a hidden activation, and an output in the action box [-1, 1]:
tanh (``tanh``, ``relu``) or linear clipped to the box (``relu_linear``, the authors' network: ReLU hidden layers and
a linear output, the env clipping the action)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

ACTIVATIONS = ("tanh", "relu", "relu_linear")


def layer_shapes(architecture: Sequence[int]) -> list[tuple[int, int]]:
    """``(out, in)`` of every layer of an architecture ``(n_in, h1, ..., n_out)``."""
    return [(int(architecture[i + 1]), int(architecture[i])) for i in range(len(architecture) - 1)]


def param_count(architecture: Sequence[int]) -> int:
    return sum(o * i + o for o, i in layer_shapes(architecture))


class MLPPolicy:
    """A decoded network. ``params`` is the flat vector W1 (row-major, out x in), b1, W2, b2, ...

    Args:
        architecture: layer widths ``(n_in, h1, ..., n_out)``.
        params: flat parameters, ``param_count(architecture)`` values.
        activation: ``tanh`` (hidden and output), ``relu`` (hidden; tanh output) or ``relu_linear`` (ReLU hidden, linear
            output clipped to [-1, 1]).
        dtype: arithmetic precision; float32 (the default) is the fast rollout path.
    """

    def __init__(
        self, architecture: Sequence[int], params: np.ndarray, activation: str = "relu_linear", dtype: type = np.float32
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; expected one of {ACTIVATIONS}")
        self.architecture = tuple(int(n) for n in architecture)
        self.dtype = np.dtype(dtype)
        flat = np.ascontiguousarray(params, dtype=self.dtype)
        expected = param_count(self.architecture)
        if flat.shape != (expected,):
            raise ValueError(f"architecture {self.architecture} needs {expected} parameters, got shape {flat.shape}")
        if not np.all(np.isfinite(flat)):
            raise ValueError("policy parameters contain NaN or Inf")
        self.activation = activation
        self.layers: list[tuple[np.ndarray, np.ndarray]] = []
        pos = 0
        for rows, cols in layer_shapes(self.architecture):
            w = flat[pos : pos + rows * cols].reshape(rows, cols)
            pos += rows * cols
            # Stored transposed so a batch of observations multiplies on the left: (n, in) @ (in, out).
            self.layers.append((np.ascontiguousarray(w.T), flat[pos : pos + rows].copy()))
            pos += rows

    @property
    def obs_dim(self) -> int:
        return self.architecture[0]

    @property
    def act_dim(self) -> int:
        return self.architecture[-1]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions for one observation ``(n_in,)`` or a batch ``(n, n_in)``, in the policy's dtype."""
        x = np.asarray(obs, dtype=self.dtype)
        last = len(self.layers) - 1
        for i, (wt, b) in enumerate(self.layers):
            x = x @ wt + b
            if i == last:
                x = np.clip(x, -1.0, 1.0) if self.activation == "relu_linear" else np.tanh(x)
            elif self.activation == "tanh":
                x = np.tanh(x)
            else:
                x = np.maximum(x, 0.0)
        return x
