"""A-MFEA-RL (Algorithm 1) as ask/tell over an explicit, serialisable state.

    engine = AMFEA(space, AMFEAConfig(pop_per_task=60), seed=0)
    while not engine.done:
        for request in engine.ask():                       # individuals still waiting for a fitness
            params = engine.decode(request.individual_id)  # the network of its task
            engine.tell([request.individual_id], [fitness_of(params, request.task)])

With survivors re-evaluated (``reevaluate``), ``ask_known`` gives P's members under their batch ids before the batch is
bred, so that they can be out while it is. ``tell`` accepts results in any order and in any grouping; a generation
advances when its last result arrives. Everything random is drawn from one generator whose state is part of the
checkpoint, and nothing depends on the order results arrive in, so the same seed and the same fitness values give the
same run bit for bit.

The generation loop, with Algorithm 1's line numbers:

- ``ask`` — lines 10-20 (:func:`.generation.make_offspring`): pair parents, draw layer masks from the RMP (eq. 4),
  layer-wise SBX, vertical transmission of the skill factor, mutation when nothing crossed;
- evaluation of every child on its own task (lines 21-24) happens outside, between ``ask`` and ``tell``;
- ``tell`` — when a batch is complete: count transfers C+/C- (line 25), select P_k per task from P u Q (lines
  28-29), update the RMP (line 30, eq. 5).

The variant (:mod:`.variants`) decides masks, mutation, selection and the update.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import AMFEAConfig
from .generation import apply_reevaluation, count_transfers, make_offspring, select_survivors
from .population import factorial_ranks
from .rmp import initial_rmp, valid_layers
from .space import UnifiedSpace
from .state import EngineState, Offspring, Population
from .variants import strategy


@dataclass(frozen=True)
class EvalRequest:
    """One individual to evaluate on its own task (its skill factor)."""

    individual_id: int
    task: int
    generation: int


class TellError(ValueError):
    """A result that cannot be accepted (unknown individual, already evaluated, non-finite fitness)."""


class AMFEA:
    """The evolutionary state and its transitions. See the module docstring for the protocol.

    Args:
        space: the unified search space (defines K, the layer slots and the gene box).
        config: hyper-parameters.
        seed: seed of the one random generator.
        task_names: optional labels of the K tasks, carried into records and checkpoints.
        reevaluate: every generation evaluates the survivors again with the offspring (for a noisy fitness, such as
            randomized goals: selection and eq. (5) then compare like with like). Off for a deterministic fitness.
    """

    def __init__(self, space: UnifiedSpace, config: AMFEAConfig | None = None, *, seed: int = 0,
                 task_names: Sequence[str] | None = None, reevaluate: bool = False,
                 state: EngineState | None = None) -> None:
        self.space, self.config, self.seed, self.reevaluate = space, config or AMFEAConfig(), int(seed), reevaluate
        k = space.num_tasks
        self.task_names = list(task_names) if task_names is not None else [f"task{i}" for i in range(k)]
        if len(self.task_names) != k:
            raise ValueError(f"{len(self.task_names)} task names for {k} tasks")
        self.variant = strategy(self.config.variant)
        self.valid = valid_layers(space.depths, space.shared_layers)
        self._spare_genes: np.ndarray | None = None  # a dead offspring gene block, reused for the next one
        self._known: dict[int, int] = {}  # ask_known's ids -> their rows of P, until the batch is bred
        if state is None:
            state = self._initial_state(np.random.Generator(np.random.PCG64(self.seed)))
        self.state = state

    def _initial_rmp(self) -> np.ndarray:
        """Line 6."""
        return initial_rmp(self.space.depths, self.space.shared_layers, self.variant.initial_rmp(self.config))

    def _initial_state(self, rng: np.random.Generator) -> EngineState:
        """Algorithm 1 lines 4-6: the RMP tensor, and P = sum P_k candidates, P_k of every skill factor."""
        state = EngineState(rng, self._initial_rmp())
        skill = np.repeat(np.arange(self.num_tasks), self.config.pop_per_task)
        state.batch = Offspring.new(self._initial_genes(rng, skill.size), skill, 0, layers=self.space.shared_layers)
        state.next_id = skill.size
        return state

    def _initial_genes(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Genes uniform in the box, or around its centre so that weights start in +-init_weight_scale."""
        lo, hi = self.space.gene_bounds
        scale = self.config.init_weight_scale
        if scale > 0:
            wl, wh = self.space.weight_bounds
            centre, half = 0.5 * (lo + hi), scale * (hi - lo) / (wh - wl)
            lo, hi = max(lo, centre - half), min(hi, centre + half)
        return rng.uniform(lo, hi, size=(n, self.space.dim)).astype(np.float32)

    # -- the state, read-only ------------------------------------------------------------------------------------
    num_tasks = property(lambda self: self.space.num_tasks)
    rmp = property(lambda self: self.state.rmp, doc="(K, K, phi_sh) RMP tensor")
    generation = property(lambda self: self.state.generation)
    population = property(lambda self: self.state.population, doc="P (None before the initial evaluation)")
    batch = property(lambda self: self.state.batch, doc="the individuals being evaluated, if any")
    env_steps_total = property(lambda self: self.state.env_steps_total)
    evaluations_total = property(lambda self: self.state.evaluations_total)
    mutation_prob = property(lambda self: self.config.mutation_prob or 1.0 / self.space.dim)

    @property
    def next_generation(self) -> int:
        """The generation of the batch being evaluated (or asked for next): 0 for the initial population."""
        return self.generation if self.population is None else self.generation + 1

    @property
    def done(self) -> bool:
        return self.population is not None and self.generation >= self.config.generations

    # -- protocol -----------------------------------------------------------------------------------------------------
    def ask(self) -> list[EvalRequest]:
        """Every individual of the current batch still waiting for its fitness (empty when done)."""
        if self.done:
            return []
        batch = self._ensure_batch()
        waiting = ~batch.told
        gen = self.next_generation
        return [EvalRequest(int(i), int(t), gen) for i, t in zip(batch.ids[waiting], batch.skill[waiting])]

    def ask_known(self) -> list[EvalRequest]:
        """The individuals of the next batch that breeding does not make, before it is bred: with survivors
        re-evaluated, P's members, under the ids :meth:`ask` will give them (the batch's last rows). They draw
        nothing random, so they may be evaluated while the children are bred (on another thread) without changing
        the run; :meth:`decode`, :meth:`skill_factor` and :meth:`pending` know them, and telling one breeds the
        batch first. Empty where the batch is already made (``ask`` has them), before P exists, when nothing is
        re-evaluated or the run is done."""
        s = self.state
        if self.done or s.batch is not None or s.population is None or not self.reevaluate:
            return []
        n = s.population.ids.size
        first = s.next_id + n  # after the n children (generation.make_offspring)
        self._known = {first + row: row for row in range(n)}
        gen = self.next_generation
        return [EvalRequest(first + row, int(t), gen) for row, t in enumerate(s.population.skill)]

    def pending(self, individual_id: int) -> bool:
        """Whether ``individual_id`` is in the current batch (or :meth:`ask_known`'s) and still waits for its
        fitness."""
        known, batch = self._known, self.batch
        if batch is None:
            return individual_id in known
        idx = int(batch.indices(np.asarray([individual_id]))[0])
        return idx >= 0 and not batch.told[idx]

    def tell(self, individual_ids: Iterable[int], fitness: Iterable[float], success: Iterable[float] | None = None,
             steps: Iterable[int] | None = None) -> list[dict]:
        """Record results. Returns the records of the generations this call completed (zero or one).

        Raises TellError, accepting none of the given results, for an id that is not pending, a repeated id, a
        non-finite fitness, a success outside [0, 1] or a negative step count.
        """
        ids = np.asarray(list(individual_ids), dtype=np.int64)
        fit = np.asarray(list(fitness), dtype=np.float64)
        suc = np.zeros(ids.size) if success is None else np.asarray(list(success), dtype=np.float64)
        stp = np.zeros(ids.size, dtype=np.int64) if steps is None else np.asarray(list(steps), dtype=np.int64)
        _check_results(ids, fit, suc, stp)
        if self.done or ids.size == 0:
            if ids.size:
                raise TellError(f"the run is complete; ids {ids.tolist()} are not pending")
            return []
        batch = self._ensure_batch()
        index = batch.indices(ids)
        bad = [int(i) for i, j in zip(ids, index) if j < 0 or batch.told[j]]
        if bad:
            raise TellError(f"ids not pending in generation {self.generation}: {bad}")
        batch.fitness[index], batch.success[index], batch.steps[index], batch.told[index] = fit, suc, stp, True
        return [self._complete_generation()] if batch.told.all() else []

    # -- Algorithm 1 ----------------------------------------------------------------------------------------------
    def _ensure_batch(self) -> Offspring:
        s = self.state
        if s.batch is None:  # lines 10-20
            s.batch = make_offspring(s.rng, s.population, s.rmp, self.valid, self.space, self.config, self.variant,
                                     s.next_id, self._spare_genes, self.reevaluate)
            self._spare_genes = None
            s.next_id += s.batch.ids.size
            self._known = {}  # in the batch now
        return s.batch

    def _complete_generation(self) -> dict:
        s, batch = self.state, self.state.batch
        children = batch.children()  # the new individuals (views of the batch's rows, no copy)
        if s.population is None:  # line 7: the initial population is evaluated
            transfers = count_transfers(batch, None)  # (none: nothing is crossed in the initial population)
            s.population = batch.copy()
        else:
            apply_reevaluation(s.population, batch)
            transfers = count_transfers(batch, s.population)  # line 25
            select_survivors(s.population, children, self.variant, [self.config.pop_per_task] * self.num_tasks,
                             self.config.clearing_radius, self.space.task_genes)
            s.rmp = self.variant.update_rmp(s.rmp, transfers, self.valid, self.config)  # line 30
            s.generation += 1
            s.deployed = {}
        self._spare_genes = batch.genes  # the next offspring batch is written into it
        s.env_steps_total += int(batch.steps.sum())
        s.evaluations_total += int(batch.ids.size)
        s.batch = None
        return self._record(batch, children, *transfers.counts(self.num_tasks, self.space.shared_layers))

    # -- queries ------------------------------------------------------------------------------------------------------
    def _find(self, individual_id: int) -> tuple[Population, int]:
        known, batch = self._known, self.batch  # in this order: breeding sets the batch, then empties known
        if batch is not None:
            idx = int(batch.indices(np.asarray([individual_id]))[0])
            if idx >= 0:
                return batch, idx
        elif individual_id in known:  # a member of P to be evaluated again, before the batch is bred
            return self.population, known[individual_id]
        if self.population is not None:
            hit = np.flatnonzero(self.population.ids == individual_id)
            if hit.size:
                return self.population, int(hit[0])
        raise KeyError(f"individual {individual_id} is neither in the current batch nor in the population")

    def genotype(self, individual_id: int) -> np.ndarray:
        group, idx = self._find(individual_id)
        return group.genes[idx]

    def skill_factor(self, individual_id: int) -> int:
        group, idx = self._find(individual_id)
        return int(group.skill[idx])

    def decode(self, individual_id: int, dtype: type = np.float32) -> np.ndarray:
        """Flat parameters (W1, b1, ...) of the individual's network for its own task."""
        group, idx = self._find(individual_id)
        return self.space.decode_flat(group.genes[idx], int(group.skill[idx]), dtype)

    def ranked(self, task: int) -> np.ndarray:
        """Population rows of ``task``'s members, best first (fitness, ties to the older)."""
        if self.population is None:
            raise RuntimeError("the initial population has not been evaluated yet")
        pop = self.population
        members = pop.members(task)
        return members[np.lexsort((pop.ids[members], -pop.fitness[members]))]

    def best(self, task: int) -> dict:
        """The policy of ``task`` that a run deploys: the best individual of the task in the population (Algorithm 1
        line 32), or the one :meth:`deploy` chose among its best after the last generation."""
        pop, rows = self.population, self.ranked(task)
        chosen = self.state.deployed.get(task)
        i = int(rows[0]) if chosen is None else int(np.flatnonzero(pop.ids == chosen)[0])
        return {"individual_id": int(pop.ids[i]), "task": task, "fitness": float(pop.fitness[i]),
                "success": float(pop.success[i]), "params": self.space.decode_flat(pop.genes[i], task),
                "rank": int(np.flatnonzero(rows == i)[0]) + 1}

    def deploy(self, chosen: dict[int, int], steps: int) -> None:
        """Make the member ``chosen[task]`` of each task the policy :meth:`best` gives (the choice by validation,
        once the run is done; a later generation forgets it), and count the ``steps`` the choice took toward the
        run's env steps. Raises before changing anything."""
        if not self.done:
            raise RuntimeError("a deployed policy is chosen once the last generation is complete")
        for task, individual_id in chosen.items():
            if individual_id not in self.population.ids[self.population.members(task)]:
                raise ValueError(f"individual {individual_id} is not a member of task {task}")
        self.state.deployed, self.state.env_steps_total = ({int(t): int(i) for t, i in chosen.items()},
                                                           self.state.env_steps_total + int(steps))

    def _record(self, batch: Offspring, children: Population, crossovers: np.ndarray, improved: np.ndarray,
                worsened: np.ndarray) -> dict:
        pop = self.population
        groups = [pop.members(k) for k in range(self.num_tasks)]
        ranks = factorial_ranks(pop.skill, pop.fitness, pop.ids)
        best = [int(g[ranks[g] == 1][0]) for g in groups]
        return {
            "generation": self.generation,
            "tasks": self.task_names,
            "best_fitness": [float(pop.fitness[i]) for i in best],
            "median_fitness": [float(np.median(pop.fitness[g])) for g in groups],
            "best_success": [float(pop.success[i]) for i in best],
            "success_rate": [float(np.mean(pop.success[g] > 0)) for g in groups],
            "offspring_success_rate": [float(np.mean(children.success[children.skill == k] > 0))
                                       if np.any(children.skill == k) else 0.0 for k in range(self.num_tasks)],
            "rmp": self.rmp.tolist(),
            "crossovers": crossovers.tolist(),
            "improvements": improved.tolist(),
            "worsenings": worsened.tolist(),
            "evaluations": int(batch.ids.size),
            "env_steps": int(batch.steps.sum()),
            "env_steps_total": self.env_steps_total,
            "evaluations_total": self.evaluations_total,
        }

    # -- checkpoint ---------------------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the whole state as ``<path>.npz`` (arrays) and ``<path>.json`` (the rest), each atomically."""
        return self.state.save(path, {"seed": self.seed, "task_names": self.task_names, "reevaluate": self.reevaluate,
                                      "config": self.config.to_dict(), "space": self.space.describe()})


def _check_results(ids: np.ndarray, fit: np.ndarray, suc: np.ndarray, stp: np.ndarray) -> None:
    if not (ids.size == fit.size == suc.size == stp.size):
        raise TellError(f"length mismatch: {ids.size} ids, {fit.size} fitness, {suc.size} success, {stp.size} steps")
    if not np.all(np.isfinite(fit)):
        raise TellError(f"non-finite fitness for ids {ids[~np.isfinite(fit)].tolist()}")
    if not np.all((suc >= 0) & (suc <= 1)):  # also catches NaN
        raise TellError(f"success outside [0, 1] for ids {ids[~((suc >= 0) & (suc <= 1))].tolist()}")
    if np.any(stp < 0):
        raise TellError(f"negative step counts for ids {ids[stp < 0].tolist()}")
    if np.unique(ids).size != ids.size:
        raise TellError(f"repeated ids in one tell: {ids.tolist()}")
