"""A-MFEA-RL and its baselines as small strategy objects: each overrides only the steps of Algorithm 1 it changes.

- :class:`Adaptive` — A-MFEA-RL: layer masks from the learned RMP tensor (eq. 4), mutation only where nothing was
  crossed, elitist selection by scalar fitness, the RMP update of eq. (5).
- :class:`NoTransfer` / :class:`FullTransfer` — rmp 0 / 1 between different tasks, never updated.
- :class:`MFEA` — classic MFEA: one scalar rmp deciding SBX over the whole genotype, mutation after every child.
- :class:`Improved` — not in the paper (docs/algorithm.md): adaptive transfer, plus success-first selection, clone
  removal before selection and mutation of every child at ``improved_mutation_genes / D``.
"""

from __future__ import annotations

import numpy as np

from .config import VARIANTS, AMFEAConfig
from .population import Clearing, elitist_selection
from .rmp import update_rmp, update_rmp_reference


class Adaptive:
    """A-MFEA-RL (Algorithm 1)."""

    name = "adaptive"
    whole_genotype = False
    """True: a crossed pair crosses every gene (MFEA); False: only the masked shared layers (and, for a same-task
    pair, that task's own layers)."""

    def initial_rmp(self, cfg: AMFEAConfig) -> float:
        """Line 6: every off-diagonal entry of the tensor at generation 0."""
        return cfg.rmp_init

    def draw_layer_masks(self, rng: np.random.Generator, rmp: np.ndarray, valid: np.ndarray, task_a: np.ndarray,
                         task_b: np.ndarray, cfg: AMFEAConfig) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (4), line 14: per pair and shared layer, ``m^l = rand < rmp[tau_a, tau_b, l]``. Returns the masks
        (pairs, phi_sh) and whether each pair crossed anything."""
        mask = rng.random((task_a.size, rmp.shape[2])) < rmp[task_a, task_b]
        return mask, mask.any(axis=1)

    def mutation(self, crossed: np.ndarray, cfg: AMFEAConfig, dim: int) -> tuple[np.ndarray, float]:
        """Lines 19-20: which children mutate, and the per-gene probability: mutation *instead of* crossover."""
        return ~crossed, cfg.mutation_prob or 1.0 / dim

    def select(self, skill: np.ndarray, fitness: np.ndarray, ids: np.ndarray, success: np.ndarray,
               sizes: list[int], clearing: Clearing | None = None) -> np.ndarray:
        """Lines 28-29: the best P_k of every task in P u Q by scalar fitness (with ``clearing``, an option beyond
        the paper, near-copies of a better one only where places would stay empty)."""
        return elitist_selection(skill, fitness, ids, sizes, clearing=clearing)

    def update_rmp(self, rmp: np.ndarray, transfers, valid: np.ndarray, cfg: AMFEAConfig) -> np.ndarray:
        """Line 30: eq. (5), in the form ``cfg.rmp_update`` names (docs/algorithm.md)."""
        bounds = {"alpha": cfg.alpha, "beta": cfg.beta, "rmp_min": cfg.rmp_min, "rmp_max": cfg.rmp_max}
        if cfg.rmp_update == "reference":
            return update_rmp_reference(rmp, transfers.helped, transfers.helping, transfers.mask, transfers.diff > 0,
                                        valid, **bounds)
        _, improved, worsened = transfers.counts(rmp.shape[0], rmp.shape[2])
        return update_rmp(rmp, improved, worsened, valid, **bounds)


class _FixedRMP(Adaptive):
    """The tensor keeps its initial values."""

    def update_rmp(self, rmp, transfers, valid, cfg):
        return rmp


class NoTransfer(_FixedRMP):
    name = "no_transfer"

    def initial_rmp(self, cfg):
        return 0.0


class FullTransfer(_FixedRMP):
    name = "full_transfer"

    def initial_rmp(self, cfg):
        return 1.0


class MFEA(_FixedRMP):
    name = "mfea"
    whole_genotype = True

    def initial_rmp(self, cfg):
        return cfg.mfea_rmp

    def draw_layer_masks(self, rng, rmp, valid, task_a, task_b, cfg):
        """Cross when both parents share a task or ``rand < mfea_rmp``: every layer both have."""
        crossed = (task_a == task_b) | (rng.random(task_a.size) < cfg.mfea_rmp)
        return crossed[:, None] & valid[task_a, task_b], crossed

    def mutation(self, crossed, cfg, dim):
        return np.ones(crossed.size, dtype=bool), cfg.mutation_prob or 1.0 / dim


class Improved(Adaptive):
    name = "improved"

    def mutation(self, crossed, cfg, dim):
        return np.ones(crossed.size, dtype=bool), min(1.0, cfg.improved_mutation_genes / dim)

    def select(self, skill, fitness, ids, success, sizes, clearing=None):
        return elitist_selection(skill, fitness, ids, sizes, success=success, distinct=True, clearing=clearing)


STRATEGIES = {cls.name: cls for cls in (Adaptive, NoTransfer, FullTransfer, MFEA, Improved)}
assert tuple(STRATEGIES) == VARIANTS, "a strategy for every variant name of the config, in its order"


def strategy(name: str) -> Adaptive:
    """The strategy object of a variant name (one of :data:`amfea_ros.core.config.VARIANTS`)."""
    return STRATEGIES[name]()
