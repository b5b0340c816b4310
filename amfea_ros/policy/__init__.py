"""The evolved policies: the network (numpy forward for rollouts, torch export for users) and the gated waypoint
controller, both decoded from a flat parameter vector by :func:`make_policy`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .mlp import ACTIVATIONS as NETWORK_ACTIVATIONS
from .mlp import MLPPolicy
from .phase import PhasePolicy

ACTIVATIONS = (*NETWORK_ACTIVATIONS, PhasePolicy.activation)
"""Every policy class's name: a network's activations, and ``phase``, the gated waypoint controller."""
Policy = MLPPolicy | PhasePolicy
"""A decoded policy: ``policy(obs)`` is its action for one observation or a batch."""


def make_policy(architecture: Sequence[int], params: np.ndarray, activation: str = "relu_linear",
                dtype: type = np.float32) -> Policy:
    """The decoded policy of ``params``: a :class:`PhasePolicy` for ``activation phase``, else an :class:`MLPPolicy`
    with that activation (``ValueError`` for parameters that do not make one)."""
    if activation == PhasePolicy.activation:
        return PhasePolicy(architecture, params, dtype)
    return MLPPolicy(architecture, params, activation, dtype)


__all__ = ["ACTIVATIONS", "MLPPolicy", "PhasePolicy", "Policy", "make_policy"]
