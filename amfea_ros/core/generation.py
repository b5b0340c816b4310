"""The steps of one generation of Algorithm 1, each a function named after the paper's words.

``make_offspring`` (lines 10-20), ``count_transfers`` (line 25) and ``select_survivors`` (lines 28-29) are what
:class:`amfea_ros.core.algorithm.AMFEA` calls; the variant (:mod:`.variants`) decides masks, mutation and selection.
Everything random comes from the ``rng`` passed in, in a fixed order, so a seed gives one run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import AMFEAConfig
from .operators import polynomial_mutation, sbx
from .population import Clearing
from .space import UnifiedSpace
from .state import Offspring, Population
from .variants import Adaptive

_CROSS_BLOCK = 1 << 20
"""Genes per SBX block: the temporaries then come from the heap rather than fresh pages, which at MT10/MT50 sizes
costs more than the arithmetic."""


@dataclass(frozen=True)
class Pairs:
    """Line 10: the random couples. Children 2i and 2i+1 descend from pair i; ``base[c]`` is child c's own parent
    (the one it starts as a copy of); with an odd P the last individual has no mate."""

    a: np.ndarray
    b: np.ndarray
    base: np.ndarray

    @property
    def child_a(self) -> np.ndarray:
        return 2 * np.arange(self.a.size)

    @property
    def child_b(self) -> np.ndarray:
        return 2 * np.arange(self.a.size) + 1


def pair_parents(rng: np.random.Generator, n: int) -> Pairs:
    """Line 10: couple all individuals at random."""
    order = rng.permutation(n)
    a, b = order[0 : n - 1 : 2], order[1:n:2]
    base = np.empty(n, dtype=np.int64)
    base[0::2][: a.size], base[1::2][: b.size] = a, b
    if n % 2:
        base[-1] = order[-1]
    return Pairs(a, b, base)


def copy_parents(genes: np.ndarray, rows: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    """Row i of the result is ``genes[rows[i]]`` (every child starts as a copy of its own parent), written into
    ``out`` (a dead batch's block) when it fits."""
    shape = (rows.size, genes.shape[1])
    if out is None or out.shape != shape or out.dtype != genes.dtype:
        out = np.empty(shape, dtype=genes.dtype)
    for row, parent in enumerate(rows.tolist()):  # row copies: 2-3x faster than np.take/fancy indexing here
        out[row] = genes[parent]
    return out


def layerwise_crossover(rng: np.random.Generator, genes: np.ndarray, pairs: Pairs, mask: np.ndarray,
                        crossed: np.ndarray, task_a: np.ndarray, same_task: np.ndarray, space: UnifiedSpace,
                        cfg: AMFEAConfig, whole_genotype: bool) -> None:
    """Line 16: SBX of each pair on the shared layers its mask selects (in place). A same-task pair also crosses
    its task's own layers; ``whole_genotype`` (MFEA) crosses every gene of a crossed pair instead."""

    def cross(rows: np.ndarray, start: int, stop: int) -> None:
        step = max(1, _CROSS_BLOCK // max(1, stop - start))
        for i in range(0, rows.size, step):
            block = rows[i : i + step]
            ia, ib = pairs.child_a[block], pairs.child_b[block]
            ca, cb = sbx(rng, genes[ia, start:stop], genes[ib, start:stop], eta=cfg.sbx_eta,
                         bounds=space.gene_bounds, variant=cfg.sbx_variant)
            genes[ia, start:stop], genes[ib, start:stop] = ca, cb

    if whole_genotype:
        cross(np.flatnonzero(crossed), 0, space.dim)
        return
    for layer in range(space.shared_layers):
        cross(np.flatnonzero(mask[:, layer]), *space.shared_layer_range(layer))
    for task in range(space.num_tasks):
        rows = np.flatnonzero(crossed & same_task & (task_a == task))
        for slot in space.task_slots[task][space.shared_layers :]:
            cross(rows, slot.start, slot.stop)


def vertical_transmission(rng: np.random.Generator, parent_skill: np.ndarray, pairs: Pairs,
                          crossed: np.ndarray) -> np.ndarray:
    """Lines 17-18: a crossed child imitates either parent's skill factor (probability 0.5 each); lines 19-20: any
    other child keeps its own parent's."""
    ta, tb = parent_skill[pairs.a], parent_skill[pairs.b]
    pick_b = rng.random((pairs.a.size, 2)) < 0.5
    skill = parent_skill[pairs.base].copy()
    skill[pairs.child_a[crossed]] = np.where(pick_b[crossed, 0], tb[crossed], ta[crossed])
    skill[pairs.child_b[crossed]] = np.where(pick_b[crossed, 1], tb[crossed], ta[crossed])
    return skill


def mutate(rng: np.random.Generator, genes: np.ndarray, rows: np.ndarray, prob: float, space: UnifiedSpace,
           cfg: AMFEAConfig) -> None:
    """Polynomial mutation of the children in ``rows`` (in place), each gene with probability ``prob``."""
    for i in rows:
        genes[i] = polynomial_mutation(rng, genes[i], eta=cfg.mutation_eta, prob=prob, bounds=space.gene_bounds)


def transfer_references(pop: Population, pairs: Pairs, skill: np.ndarray, mask: np.ndarray,
                        crossed: np.ndarray) -> dict[str, np.ndarray]:
    """For the C+/C- counters: each crossed child is compared with the parent whose skill factor it inherited (its
    own parent when both share it); the other parent is the helping one. A mutation-only child has helping -1.
    The parent's fitness is read when the generation completes, so that with re-evaluation the child and the parent
    are compared on the same goals."""
    n = pairs.base.size
    helping = np.full(n, -1, dtype=np.int64)
    ref = pairs.base.copy()
    child_mask = np.zeros((n, mask.shape[1]), dtype=bool)
    mate = np.empty(n, dtype=np.int64)
    mate[pairs.child_a], mate[pairs.child_b] = pairs.b, pairs.a
    for rows in (pairs.child_a[crossed], pairs.child_b[crossed]):
        own = pop.skill[pairs.base[rows]] == skill[rows]
        ref[rows] = np.where(own, pairs.base[rows], mate[rows])
        helping[rows] = pop.skill[np.where(own, mate[rows], pairs.base[rows])]
        child_mask[rows] = mask[crossed]
    return {"ref_row": np.where(helping >= 0, ref, -1), "helping": helping, "mask": child_mask,
            "source_row": np.full(n, -1, dtype=np.int64)}


def make_offspring(rng: np.random.Generator, pop: Population, rmp: np.ndarray, valid: np.ndarray,
                   space: UnifiedSpace, cfg: AMFEAConfig, variant: Adaptive, first_id: int,
                   spare_genes: np.ndarray | None = None, reevaluate: bool = False) -> Offspring:
    """Algorithm 1 lines 10-20: Q, the offspring of one generation, ready to be evaluated; with ``reevaluate``
    followed by one row per member of P, to be evaluated again with Q (see :func:`reevaluation_rows`)."""
    n = pop.skill.size
    pairs = pair_parents(rng, n)
    sources = np.concatenate([pairs.base, np.arange(n)]) if reevaluate else pairs.base
    genes = copy_parents(pop.genes, sources, spare_genes)
    ta, tb = pop.skill[pairs.a], pop.skill[pairs.b]
    mask, crossed = variant.draw_layer_masks(rng, rmp, valid, ta, tb, cfg)
    layerwise_crossover(rng, genes, pairs, mask, crossed, ta, ta == tb, space, cfg, variant.whole_genotype)
    skill = vertical_transmission(rng, pop.skill, pairs, crossed)
    crossed_child = np.zeros(skill.size, dtype=bool)
    crossed_child[pairs.child_a[crossed]] = crossed_child[pairs.child_b[crossed]] = True
    mutants, prob = variant.mutation(crossed_child, cfg, space.dim)
    mutate(rng, genes, np.flatnonzero(mutants), prob, space, cfg)
    transfer = transfer_references(pop, pairs, skill, mask, crossed)
    if reevaluate:
        skill = np.concatenate([skill, pop.skill])
        transfer = {"ref_row": np.concatenate([transfer["ref_row"], np.full(n, -1, dtype=np.int64)]),
                    "helping": np.concatenate([transfer["helping"], np.full(n, -1, dtype=np.int64)]),
                    "mask": np.concatenate([transfer["mask"], np.zeros_like(transfer["mask"])]),
                    "source_row": np.concatenate([transfer["source_row"], np.arange(n, dtype=np.int64)])}
    return Offspring.new(genes, skill, first_id, **transfer)


def apply_reevaluation(pop: Population, batch: Offspring) -> None:
    """The survivors' fitness, success and steps become those measured with this generation's offspring (common
    random numbers: with randomized goals, an old fitness was earned on other goals)."""
    rows = np.flatnonzero(batch.source_row >= 0)
    src = batch.source_row[rows]
    pop.fitness[src], pop.success[src], pop.steps[src] = batch.fitness[rows], batch.success[rows], batch.steps[rows]


@dataclass(frozen=True)
class Transfers:
    """Line 25: every crossed child of a batch, in child order: the task it was evaluated on (the helped task), its
    mate's task (the helping one), the shared layers crossed, and its fitness minus its reference parent's."""

    helped: np.ndarray
    helping: np.ndarray
    mask: np.ndarray
    diff: np.ndarray

    def counts(self, num_tasks: int, layers: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Crossovers, C+ (child better) and C- (child worse) per (helped task, helping task, layer)."""
        crossovers = np.zeros((num_tasks, num_tasks, layers), dtype=np.int64)
        improved, worsened = np.zeros_like(crossovers), np.zeros_like(crossovers)
        for counts, sel in ((crossovers, slice(None)), (improved, self.diff > 0), (worsened, self.diff < 0)):
            r, layer = np.nonzero(self.mask[sel])
            np.add.at(counts, (self.helped[sel][r], self.helping[sel][r], layer), 1)
        return crossovers, improved, worsened


def count_transfers(batch: Offspring, pop: Population | None) -> Transfers:
    """Line 25: the crossed children of the batch, each compared with its reference parent."""
    rows = np.flatnonzero(batch.helping >= 0)
    diff = (batch.fitness[rows] - pop.fitness[batch.ref_row[rows]]) if rows.size else np.zeros(0)
    return Transfers(batch.skill[rows], batch.helping[rows], batch.mask[rows], diff)


def select_survivors(pop: Population, batch: Population, variant: Adaptive, sizes: list[int],
                     clearing_radius: float = 0.0, task_genes: Sequence[np.ndarray] = ()) -> None:
    """Lines 28-29: P' = P u Q, keep the best P_k of every task (``clearing_radius`` > 0: with clearing, an option
    beyond the paper, over each task's ``task_genes``). P is written in place: the offspring that survive take the
    rows of the parents that did not (row order carries no meaning; pairing permutes it anyway)."""
    merged = {key: np.concatenate([getattr(pop, key), getattr(batch, key)])
              for key in ("skill", "fitness", "ids", "success")}
    clearing = None
    if clearing_radius > 0:
        clearing = Clearing((pop.genes, batch.genes), task_genes, clearing_radius)
    keep = variant.select(merged["skill"], merged["fitness"], merged["ids"], merged["success"], sizes, clearing)
    n_old = pop.ids.size
    from_new = keep[keep >= n_old] - n_old
    dropped = np.setdiff1d(np.arange(n_old), keep[keep < n_old], assume_unique=True)
    for key, value in pop.arrays().items():
        if key == "genes":  # row by row: no temporary copy of every surviving child's genotype
            for row, new in zip(dropped.tolist(), from_new.tolist()):
                value[row] = batch.genes[new]
        else:
            value[dropped] = getattr(batch, key)[from_new]
