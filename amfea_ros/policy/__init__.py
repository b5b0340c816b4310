"""The evolved policy network: numpy forward for rollouts, torch export for users."""

from .mlp import ACTIVATIONS, MLPPolicy

__all__ = ["ACTIVATIONS", "MLPPolicy"]
