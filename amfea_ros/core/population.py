"""Multifactorial population bookkeeping of Section III-B: factorial rank, scalar fitness, elitist selection (and
clearing, an option beyond the paper).

Every individual is evaluated on its own task only (its skill factor); its factorial cost on any other task is
+infinity, so its best factorial rank is its rank among the individuals of its own task. Fitness is maximised
(returns), so rank 1 is the highest fitness; ties go to the older individual (lower id), which makes selection
deterministic and keeps an incumbent against an equal newcomer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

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
    clearing: Clearing | None = None,
) -> np.ndarray:
    """Indices of the survivors of P u Q: the ``pop_per_task[k]`` best of every task k by scalar fitness.

    Survivors are returned grouped by task and sorted by rank within a task. The paper's selection is the default;
    two options serve the ``improved`` variant: ``success`` ranks individuals with success > 0 before the others
    (fitness decides within each group), and ``distinct`` passes over candidates whose fitness equals that of a
    better-ranked one of the same task (clones). ``clearing`` passes over candidates near a better-ranked one that
    is kept, in gene space (:class:`Clearing`). The passed-over fill, in rank order, only places that would
    otherwise stay empty.
    """
    key = fitness if success is None else fitness + np.where(np.asarray(success) > 0, _SUCCESS_FIRST, 0.0)
    ranks = factorial_ranks(skill_factor, key, ids)
    keep = []
    for task, size in enumerate(pop_per_task):
        members = np.flatnonzero(skill_factor == task)
        if members.size < size:
            raise ValueError(f"task {task} has {members.size} candidates for {size} places")
        ordered = members[np.argsort(ranks[members])]
        passed = np.zeros(ordered.size, dtype=bool)
        if distinct:
            _, first = np.unique(fitness[ordered], return_index=True)
            passed[:] = True
            passed[first] = False  # the best-ranked of each fitness value
        if clearing is not None:
            passed = clearing.passed(ordered, task, passed)
        keep.append(np.concatenate([ordered[~passed], ordered[passed]])[:size])
    return np.concatenate(keep)


@dataclass(frozen=True)
class Clearing:
    """Clearing with a niche capacity of one (Pétrowski 1996, "A clearing procedure as a niching method for genetic
    algorithms"): in rank order, a candidate whose genes lie within ``radius`` of a candidate already kept (root
    mean square difference over its task's own genes, ``task_genes[task]``) is passed over."""

    blocks: Sequence[np.ndarray]
    """The candidates' genotypes, (n_i, D) each: candidate j is row j of their concatenation (P, then Q)."""
    task_genes: Sequence[np.ndarray]
    """Per task, the genotype indices its network decodes."""
    radius: float

    def _genes(self, rows: np.ndarray, task: int) -> np.ndarray:
        cols, out, start = self.task_genes[task], np.empty((rows.size, len(self.task_genes[task]))), 0
        for block in self.blocks:
            inside = (rows >= start) & (rows < start + len(block))
            out[inside] = block[np.ix_(rows[inside] - start, cols)]
            start += len(block)
        return out

    def passed(self, ordered: np.ndarray, task: int, already: np.ndarray) -> np.ndarray:
        """Which of ``ordered`` (one task's candidates in rank order) are passed over: those ``already`` passed
        over (clones), and those near a better one that is kept."""
        genes, passed, kept = self._genes(ordered, task), already.copy(), []
        for i in np.flatnonzero(~already):
            if kept and np.sqrt(np.mean((genes[kept] - genes[i]) ** 2, axis=1)).min() < self.radius:
                passed[i] = True
            else:
                kept.append(i)
        return passed


_SUCCESS_FIRST = 1e9
"""Added to the selection key of successful individuals: above any Metaworld return (at most 10 per step)."""
