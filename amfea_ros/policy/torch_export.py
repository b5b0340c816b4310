"""Export a decoded policy to torch (an ``nn.Module`` or a TorchScript file). torch is imported only here."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from .mlp import MLPPolicy


def to_torch(architecture: Sequence[int], params: np.ndarray, activation: str = "relu_linear",
             dtype: type = np.float32):
    """An ``nn.Sequential`` computing :class:`MLPPolicy` with the same parameters, in ``dtype`` (float32/float64)."""
    import torch
    from torch import nn

    if activation == "phase":
        raise ValueError("a phase-structured policy (activation phase) has no torch export: serve it, or run it "
                         "with amfea_ros.policy.make_policy")
    policy = MLPPolicy(architecture, params, activation, dtype)
    modules: list[nn.Module] = []
    last = len(policy.layers) - 1
    for i, (wt, b) in enumerate(policy.layers):
        linear = nn.Linear(wt.shape[0], wt.shape[1], dtype=torch.from_numpy(b).dtype)
        with torch.no_grad():
            linear.weight.copy_(torch.from_numpy(np.ascontiguousarray(wt.T)))
            linear.bias.copy_(torch.from_numpy(b))
        modules.append(linear)
        if i == last:
            modules.append(nn.Hardtanh(-1.0, 1.0) if activation == "relu_linear" else nn.Tanh())
        else:
            modules.append(nn.Tanh() if activation == "tanh" else nn.ReLU())
    return nn.Sequential(*modules).eval()


def export_torchscript(
    path: str | os.PathLike,
    architecture: Sequence[int],
    params: np.ndarray,
    activation: str = "relu_linear",
    dtype: type = np.float32,
) -> str:
    """Write a TorchScript file of the policy; load it with ``torch.jit.load(path)``."""
    import torch

    scripted = torch.jit.script(to_torch(architecture, params, activation, dtype))
    scripted.save(str(path))
    return str(path)
