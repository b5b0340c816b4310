"""Multifactorial population bookkeeping of Section III-B: factorial rank, scalar fitness, elitist selection.

Every individual is evaluated on its own task only (its skill factor); its factorial cost on any other task is
+infinity, so its best factorial rank is its rank among the individuals of its own task. Fitness is maximised
(returns), so rank 1 is the highest fitness; ties go to the older individual (lower id), which makes selection
deterministic and keeps an incumbent against an equal newcomer.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def factorial_ranks(skill_factor: np.ndarray, fitness: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Rank (1 = best) of each individual among those sharing its skill factor."""
    ranks = np.zeros(len(fitness), dtype=np.int64)
    for task in np.unique(skill_factor):
        members = np.flatnonzero(skill_factor == task)
        order = members[np.lexsort((ids[members], -fitness[members]))]
        ranks[order] = np.arange(1, order.size + 1)
    return ranks


def scalar_fitness(skill_factor: np.ndarray, fitness: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """phi^p = 1 / min_k r_k^p."""
    return 1.0 / factorial_ranks(skill_factor, fitness, ids)


def elitist_selection(
    skill_factor: np.ndarray, fitness: np.ndarray, ids: np.ndarray, pop_per_task: Sequence[int]
) -> np.ndarray:
    """Indices of the survivors of P u Q: the ``pop_per_task[k]`` best of every task k by scalar fitness.

    Survivors are returned grouped by task and sorted by rank within a task.
    """
    ranks = factorial_ranks(skill_factor, fitness, ids)
    keep = []
    for task, size in enumerate(pop_per_task):
        members = np.flatnonzero(skill_factor == task)
        if members.size < size:
            raise ValueError(f"task {task} has {members.size} candidates for {size} places")
        keep.append(members[np.argsort(ranks[members])][:size])
    return np.concatenate(keep)
