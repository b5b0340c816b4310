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
    skill_factor: np.ndarray,
    fitness: np.ndarray,
    ids: np.ndarray,
    pop_per_task: Sequence[int],
    *,
    success: np.ndarray | None = None,
    distinct: bool = False,
) -> np.ndarray:
    """Indices of the survivors of P u Q: the ``pop_per_task[k]`` best of every task k by scalar fitness.

    Survivors are returned grouped by task and sorted by rank within a task. The paper's selection is the default;
    two options serve the ``improved`` variant: ``success`` ranks individuals with success > 0 before the others
    (fitness decides within each group), and ``distinct`` passes over candidates whose fitness equals that of a
    better-ranked one of the same task (clones), taking them only if places would otherwise stay empty.
    """
    key = fitness if success is None else fitness + np.where(np.asarray(success) > 0, _SUCCESS_FIRST, 0.0)
    ranks = factorial_ranks(skill_factor, key, ids)
    keep = []
    for task, size in enumerate(pop_per_task):
        members = np.flatnonzero(skill_factor == task)
        if members.size < size:
            raise ValueError(f"task {task} has {members.size} candidates for {size} places")
        ordered = members[np.argsort(ranks[members])]
        if distinct:
            _, first = np.unique(fitness[ordered], return_index=True)
            unique = np.zeros(ordered.size, dtype=bool)
            unique[first] = True  # the best-ranked of each fitness value
            ordered = np.concatenate([ordered[unique], ordered[~unique]])
        keep.append(ordered[:size])
    return np.concatenate(keep)


_SUCCESS_FIRST = 1e9
"""Added to the selection key of successful individuals: above any Metaworld return (at most 10 per step)."""
