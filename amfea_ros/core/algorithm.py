"""A-MFEA-RL (Algorithm 1) as ask/tell over an explicit, serialisable state.

    engine = AMFEA(space, AMFEAConfig(pop_per_task=60), seed=0)
    while not engine.done:
        for request in engine.ask():                       # individuals still waiting for a fitness
            params = engine.decode(request.individual_id)  # the network of its task
            engine.tell([request.individual_id], [fitness_of(params, request.task)])

``tell`` accepts results in any order and in any grouping; a generation advances when its last result arrives.
Everything random is drawn from one generator whose state is part of the checkpoint, and nothing depends on the
order results arrive in, so the same seed and the same fitness values give the same run bit for bit.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import ADAPTIVE_VARIANTS, AMFEAConfig
from .operators import polynomial_mutation, sbx
from .population import elitist_selection, factorial_ranks
from .rmp import initial_rmp, update_rmp, valid_layers
from .space import UnifiedSpace

CHECKPOINT_FORMAT = 1
_CROSS_BLOCK = 1 << 20
"""Genes per SBX block in offspring creation."""


@dataclass(frozen=True)
class EvalRequest:
    """One individual to evaluate on its own task (its skill factor)."""

    individual_id: int
    task: int
    generation: int


class TellError(ValueError):
    """A result that cannot be accepted (unknown individual, already evaluated, non-finite fitness)."""


def _group(skill: np.ndarray, num_tasks: int) -> list[np.ndarray]:
    return [np.flatnonzero(skill == k) for k in range(num_tasks)]


class AMFEA:
    """The evolutionary state and its transitions. See the module docstring for the protocol.

    Args:
        space: the unified search space (defines K, the layer slots and the gene box).
        config: hyper-parameters.
        seed: seed of the one random generator.
        task_names: optional labels of the K tasks, carried into records and checkpoints.
    """

    def __init__(
        self,
        space: UnifiedSpace,
        config: AMFEAConfig | None = None,
        *,
        seed: int = 0,
        task_names: Sequence[str] | None = None,
    ) -> None:
        self.space = space
        self.config = config or AMFEAConfig()
        self.seed = int(seed)
        k = space.num_tasks
        self.task_names = list(task_names) if task_names is not None else [f"task{i}" for i in range(k)]
        if len(self.task_names) != k:
            raise ValueError(f"{len(self.task_names)} task names for {k} tasks")
        self.rng = np.random.Generator(np.random.PCG64(self.seed))
        self.valid = valid_layers(space.depths, space.shared_layers)
        self.rmp = initial_rmp(space.depths, space.shared_layers, self._initial_off_diagonal())
        self.mutation_prob = self.config.mutation_prob or 1.0 / space.dim
        self.generation = 0
        self.next_id = 0
        self.env_steps_total = 0
        self.evaluations_total = 0
        self.population: dict[str, np.ndarray] | None = None
        self._spare_genes: np.ndarray | None = None  # a dead offspring gene block, reused for the next one
        # Algorithm 1 lines 4-5: P = sum P_k candidates, P_k of every skill factor.
        skill = np.repeat(np.arange(k), self.config.pop_per_task)
        self.batch = self._new_batch(self._initial_genes(skill.size), skill)

    # -- setup --------------------------------------------------------------------------------------------------------
    def _initial_off_diagonal(self) -> float:
        variant = self.config.variant
        return {"adaptive": self.config.rmp_init, "improved": self.config.rmp_init, "no_transfer": 0.0,
                "full_transfer": 1.0}.get(variant, self.config.mfea_rmp)

    def _initial_genes(self, n: int) -> np.ndarray:
        lo, hi = self.space.gene_bounds
        scale = self.config.init_weight_scale
        if scale is not None:
            wl, wh = self.space.weight_bounds
            centre, half = 0.5 * (lo + hi), scale * (hi - lo) / (wh - wl)
            lo, hi = max(lo, centre - half), min(hi, centre + half)
        return self.rng.uniform(lo, hi, size=(n, self.space.dim)).astype(np.float32)

    def _new_batch(self, genes: np.ndarray, skill: np.ndarray, **parents: np.ndarray) -> dict[str, np.ndarray]:
        n = skill.size
        ids = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        self.next_id += n
        batch = {
            "genes": genes,
            "skill": skill.astype(np.int64),
            "ids": ids,
            "fitness": np.full(n, np.nan),
            "success": np.zeros(n),
            "steps": np.zeros(n, dtype=np.int64),
            "told": np.zeros(n, dtype=bool),
            # Parent information for the C+/C- counters; helping = -1 marks a mutation-only child.
            "ref_fitness": np.full(n, np.nan),
            "helping": np.full(n, -1, dtype=np.int64),
            "mask": np.zeros((n, self.space.shared_layers), dtype=bool),
        }
        batch.update(parents)
        return batch

    # -- protocol -----------------------------------------------------------------------------------------------------
    @property
    def num_tasks(self) -> int:
        return self.space.num_tasks

    @property
    def done(self) -> bool:
        return self.population is not None and self.generation >= self.config.generations

    def ask(self) -> list[EvalRequest]:
        """Every individual of the current batch still waiting for its fitness (empty when done)."""
        if self.done:
            return []
        self._ensure_batch()
        told = self.batch["told"]
        gen = self.generation if self.population is None else self.generation + 1
        return [
            EvalRequest(int(i), int(t), gen)
            for i, t in zip(self.batch["ids"][~told], self.batch["skill"][~told])
        ]

    def pending(self, individual_id: int) -> bool:
        """Whether ``individual_id`` is in the current batch and still waits for its fitness."""
        idx = self._batch_index(individual_id)
        return idx is not None and not self.batch["told"][idx]

    def tell(
        self,
        individual_ids: Iterable[int],
        fitness: Iterable[float],
        success: Iterable[float] | None = None,
        steps: Iterable[int] | None = None,
    ) -> list[dict]:
        """Record results. Returns the records of the generations this call completed (zero or one).

        Raises TellError, accepting none of the given results, for an id that is not pending, a repeated id, a
        non-finite fitness, a success outside [0, 1] or a negative step count.
        """
        ids = np.asarray(list(individual_ids), dtype=np.int64)
        fit = np.asarray(list(fitness), dtype=np.float64)
        suc = np.zeros(ids.size) if success is None else np.asarray(list(success), dtype=np.float64)
        stp = np.zeros(ids.size, dtype=np.int64) if steps is None else np.asarray(list(steps), dtype=np.int64)
        if not (ids.size == fit.size == suc.size == stp.size):
            raise TellError(
                f"length mismatch: {ids.size} ids, {fit.size} fitness, {suc.size} success, {stp.size} steps"
            )
        if not np.all(np.isfinite(fit)):
            raise TellError(f"non-finite fitness for ids {ids[~np.isfinite(fit)].tolist()}")
        if not np.all((suc >= 0) & (suc <= 1)):  # also catches NaN
            raise TellError(f"success outside [0, 1] for ids {ids[~((suc >= 0) & (suc <= 1))].tolist()}")
        if np.any(stp < 0):
            raise TellError(f"negative step counts for ids {ids[stp < 0].tolist()}")
        if np.unique(ids).size != ids.size:
            raise TellError(f"repeated ids in one tell: {ids.tolist()}")
        if self.done or ids.size == 0:
            if ids.size:
                raise TellError(f"the run is complete; ids {ids.tolist()} are not pending")
            return []
        self._ensure_batch()
        index = self._batch_indices(ids)
        bad = [int(i) for i, j in zip(ids, index) if j < 0 or self.batch["told"][j]]
        if bad:
            raise TellError(f"ids not pending in generation {self.generation}: {bad}")
        self.batch["fitness"][index] = fit
        self.batch["success"][index] = suc
        self.batch["steps"][index] = stp
        self.batch["told"][index] = True
        if not self.batch["told"].all():
            return []
        return [self._complete_generation()]

    # -- Algorithm 1 ----------------------------------------------------------------------------------------------
    def _ensure_batch(self) -> None:
        if self.batch is None:
            self.batch = self._make_offspring()

    def _make_offspring(self) -> dict[str, np.ndarray]:
        """Algorithm 1 lines 10-27 (up to evaluation): pairing, masks, SBX or mutation, vertical transmission."""
        pop, cfg, space, rng = self.population, self.config, self.space, self.rng
        n = pop["skill"].size
        order = rng.permutation(n)  # line 10: couple all individuals at random
        pa, pb = order[0 : n - 1 : 2], order[1:n:2]
        ta, tb = pop["skill"][pa], pop["skill"][pb]
        base = np.empty(n, dtype=np.int64)
        base[0::2][: pa.size], base[1::2][: pb.size] = pa, pb
        if n % 2:
            base[-1] = order[-1]
        spare, self._spare_genes = self._spare_genes, None
        if spare is None or spare.shape != pop["genes"].shape or spare.dtype != pop["genes"].dtype:
            spare = np.empty_like(pop["genes"])
        for row, parent in enumerate(base.tolist()):  # row copies: 2-3x faster than np.take/fancy indexing here
            spare[row] = pop["genes"][parent]
        genes = spare
        same = ta == tb
        if cfg.variant == "mfea":
            # Classic MFEA: cross (whole genotype) if same task or rand < rmp; mutation follows crossover.
            crossed = same | (rng.random(pa.size) < cfg.mfea_rmp)
            mask = crossed[:, None] & self.valid[ta, tb]
        else:
            # Eq. (4), line 14: one mask per pair from rmp[tau_p, tau_p', l].
            mask = rng.random((pa.size, space.shared_layers)) < self.rmp[ta, tb]
            crossed = mask.any(axis=1)
        child_a, child_b = 2 * np.arange(pa.size), 2 * np.arange(pa.size) + 1

        def cross(rows: np.ndarray, start: int, stop: int) -> None:
            # In blocks of about a million genes: the temporaries then come from the heap rather than fresh pages,
            # which at MT10/MT50 sizes costs more than the arithmetic.
            step = max(1, _CROSS_BLOCK // max(1, stop - start))
            for i in range(0, rows.size, step):
                block = rows[i : i + step]
                ia, ib = child_a[block], child_b[block]
                ca, cb = sbx(
                    rng, genes[ia, start:stop], genes[ib, start:stop],
                    eta=cfg.sbx_eta, bounds=space.gene_bounds, variant=cfg.sbx_variant,
                )
                genes[ia, start:stop], genes[ib, start:stop] = ca, cb

        if cfg.variant == "mfea":
            cross(np.flatnonzero(crossed), 0, space.dim)
        else:
            for layer in range(space.shared_layers):  # line 16: SBX on the selected shared layers only
                cross(np.flatnonzero(mask[:, layer]), *space.shared_layer_range(layer))
            for task in range(self.num_tasks):  # same-task pairs also cross their task's own layers
                rows = np.flatnonzero(crossed & same & (ta == task))
                for slot in space.task_slots[task][space.shared_layers :]:
                    cross(rows, slot.start, slot.stop)

        # Lines 17-18: vertical cultural transmission; lines 19-20: otherwise mutation and own skill factor.
        pick_b = rng.random((pa.size, 2)) < 0.5
        skill = pop["skill"][base].copy()
        skill[child_a[crossed]] = np.where(pick_b[crossed, 0], tb[crossed], ta[crossed])
        skill[child_b[crossed]] = np.where(pick_b[crossed, 1], tb[crossed], ta[crossed])
        mutate = np.ones(n, dtype=bool)
        prob = self.mutation_prob
        if cfg.variant == "improved":  # every child, with a stronger rate
            prob = min(1.0, cfg.improved_mutation_genes / space.dim)
        elif cfg.variant != "mfea":  # A-MFEA-RL: mutation *instead of* crossover, never both
            mutate[child_a[crossed]] = mutate[child_b[crossed]] = False
        for i in np.flatnonzero(mutate):
            genes[i] = polynomial_mutation(rng, genes[i], eta=cfg.mutation_eta, prob=prob, bounds=space.gene_bounds)

        # Each crossed child is compared with the parent whose skill factor it inherited (its base parent when both
        # parents share it); the other parent is the "helping" one.
        helping = np.full(n, -1, dtype=np.int64)
        ref = base.copy()
        child_mask = np.zeros((n, space.shared_layers), dtype=bool)
        mate = np.empty(n, dtype=np.int64)
        mate[child_a], mate[child_b] = pb, pa
        for rows in (child_a[crossed], child_b[crossed]):
            own = pop["skill"][base[rows]] == skill[rows]
            ref[rows] = np.where(own, base[rows], mate[rows])
            other = np.where(own, mate[rows], base[rows])
            helping[rows] = pop["skill"][other]
            child_mask[rows] = mask[crossed]
        return self._new_batch(
            genes, skill, ref_fitness=np.where(helping >= 0, pop["fitness"][ref], np.nan), helping=helping,
            mask=child_mask,
        )

    def _complete_generation(self) -> dict:
        batch, k, layers = self.batch, self.num_tasks, self.space.shared_layers
        keys = ("genes", "skill", "ids", "fitness", "success", "steps")
        crossovers = np.zeros((k, k, layers), dtype=np.int64)
        improved = np.zeros_like(crossovers)
        worsened = np.zeros_like(crossovers)
        if self.population is None:  # line 7: the initial population is evaluated
            self.population = {key: batch[key].copy() for key in keys}
            self._spare_genes = batch["genes"]
        else:
            # Line 25: C+/C- for every crossed child, per (helped task, helping task, layer).
            rows = np.flatnonzero(batch["helping"] >= 0)
            helped, helping = batch["skill"][rows], batch["helping"][rows]
            diff = batch["fitness"][rows] - batch["ref_fitness"][rows]
            for counts, sel in ((crossovers, slice(None)), (improved, diff > 0), (worsened, diff < 0)):
                r, layer = np.nonzero(batch["mask"][rows][sel])
                np.add.at(counts, (helped[sel][r], helping[sel][r], layer), 1)
            # Lines 28-29: P' = P u Q, keep the best P_k of every task by scalar fitness.
            merged = {key: np.concatenate([self.population[key], batch[key]])
                      for key in ("skill", "fitness", "ids", "success")}
            improved_variant = self.config.variant == "improved"
            keep = elitist_selection(
                merged["skill"], merged["fitness"], merged["ids"], [self.config.pop_per_task] * k,
                success=merged["success"] if improved_variant else None, distinct=improved_variant,
            )
            # P' is written in place: the offspring that survive take the rows of the parents that did not (the
            # population's row order carries no meaning; pairing permutes it anyway).
            n_old = self.population["ids"].size
            from_new = keep[keep >= n_old] - n_old
            dropped = np.setdiff1d(np.arange(n_old), keep[keep < n_old], assume_unique=True)
            for key in keys:
                self.population[key][dropped] = batch[key][from_new]
            self._spare_genes = batch["genes"]  # the next offspring batch is written into it
            # Line 30: eq. (5).
            if self.config.variant in ADAPTIVE_VARIANTS:
                cfg = self.config
                self.rmp = update_rmp(
                    self.rmp, improved, worsened, self.valid,
                    alpha=cfg.alpha, beta=cfg.beta, rmp_min=cfg.rmp_min, rmp_max=cfg.rmp_max,
                )
            self.generation += 1
        self.env_steps_total += int(batch["steps"].sum())
        self.evaluations_total += int(batch["ids"].size)
        record = self._record(batch, crossovers, improved, worsened)
        self.batch = None
        return record

    # -- queries ------------------------------------------------------------------------------------------------------
    def _batch_index(self, individual_id: int) -> int | None:
        idx = self._batch_indices(np.asarray([individual_id]))[0]
        return None if idx < 0 else int(idx)

    def _batch_indices(self, ids: np.ndarray) -> np.ndarray:
        """Positions of ``ids`` in the current batch (-1 where absent). Batch ids are consecutive."""
        if self.batch is None:
            return np.full(ids.size, -1)
        first, n = int(self.batch["ids"][0]), self.batch["ids"].size
        pos = ids - first
        return np.where((pos >= 0) & (pos < n), pos, -1)

    def _find(self, individual_id: int) -> tuple[dict[str, np.ndarray], int]:
        idx = self._batch_index(individual_id)
        if idx is not None:
            return self.batch, idx
        if self.population is not None:
            hit = np.flatnonzero(self.population["ids"] == individual_id)
            if hit.size:
                return self.population, int(hit[0])
        raise KeyError(f"individual {individual_id} is neither in the current batch nor in the population")

    def genotype(self, individual_id: int) -> np.ndarray:
        group, idx = self._find(individual_id)
        return group["genes"][idx]

    def skill_factor(self, individual_id: int) -> int:
        group, idx = self._find(individual_id)
        return int(group["skill"][idx])

    def decode(self, individual_id: int, dtype: type = np.float32) -> np.ndarray:
        """Flat parameters (W1, b1, ...) of the individual's network for its own task."""
        group, idx = self._find(individual_id)
        return self.space.decode_flat(group["genes"][idx], int(group["skill"][idx]), dtype)

    def best(self, task: int) -> dict:
        """The best individual of ``task`` in the population (Algorithm 1 line 32)."""
        if self.population is None:
            raise RuntimeError("the initial population has not been evaluated yet")
        pop = self.population
        members = np.flatnonzero(pop["skill"] == task)
        i = members[np.lexsort((pop["ids"][members], -pop["fitness"][members]))[0]]
        return {
            "individual_id": int(pop["ids"][i]),
            "task": task,
            "fitness": float(pop["fitness"][i]),
            "success": float(pop["success"][i]),
            "params": self.space.decode_flat(pop["genes"][i], task),
        }

    def _record(self, batch: dict, crossovers: np.ndarray, improved: np.ndarray, worsened: np.ndarray) -> dict:
        pop = self.population
        groups = _group(pop["skill"], self.num_tasks)
        ranks = factorial_ranks(pop["skill"], pop["fitness"], pop["ids"])
        best = [int(g[ranks[g] == 1][0]) for g in groups]
        return {
            "generation": self.generation,
            "tasks": self.task_names,
            "best_fitness": [float(pop["fitness"][i]) for i in best],
            "median_fitness": [float(np.median(pop["fitness"][g])) for g in groups],
            "best_success": [float(pop["success"][i]) for i in best],
            "success_rate": [float(np.mean(pop["success"][g] > 0)) for g in groups],
            "offspring_success_rate": [float(np.mean(batch["success"][batch["skill"] == k] > 0))
                                       if np.any(batch["skill"] == k) else 0.0 for k in range(self.num_tasks)],
            "rmp": self.rmp.tolist(),
            "crossovers": crossovers.tolist(),
            "improvements": improved.tolist(),
            "worsenings": worsened.tolist(),
            "evaluations": int(batch["ids"].size),
            "env_steps": int(batch["steps"].sum()),
            "env_steps_total": self.env_steps_total,
            "evaluations_total": self.evaluations_total,
        }

    # -- checkpoint ---------------------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the whole state as ``<path>.npz`` (arrays) and ``<path>.json`` (the rest), each atomically."""
        path = Path(path)
        arrays = {"rmp": self.rmp}
        for prefix, group in (("pop_", self.population), ("batch_", self.batch)):
            for key, value in (group or {}).items():
                arrays[prefix + key] = value
        meta = {
            "format": CHECKPOINT_FORMAT,
            "seed": self.seed,
            "task_names": self.task_names,
            "config": self.config.to_dict(),
            "space": self.space.describe(),
            "generation": self.generation,
            "next_id": self.next_id,
            "env_steps_total": self.env_steps_total,
            "evaluations_total": self.evaluations_total,
            "has_population": self.population is not None,
            "has_batch": self.batch is not None,
            "rng_state": self.rng.bit_generator.state,
        }
        _atomic_write(path.with_suffix(".npz"), lambda f: np.savez(f, **arrays))
        _atomic_write(path.with_suffix(".json"), lambda f: f.write(json.dumps(meta, indent=1).encode()))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> AMFEA:
        """Rebuild an engine from :meth:`save` output; it continues exactly where the saved one stood."""
        path = Path(path)
        meta = json.loads(path.with_suffix(".json").read_text())
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: checkpoint format {meta.get('format')}, expected {CHECKPOINT_FORMAT}")
        s = meta["space"]
        space = UnifiedSpace(
            s["architectures"], shared_layers=s["shared_layers"],
            gene_bounds=tuple(s["gene_bounds"]), weight_bounds=tuple(s["weight_bounds"]),
        )
        engine = cls.__new__(cls)
        engine.space = space
        engine.config = AMFEAConfig.from_dict(meta["config"])
        engine.seed = meta["seed"]
        engine.task_names = meta["task_names"]
        engine.valid = valid_layers(space.depths, space.shared_layers)
        engine.mutation_prob = engine.config.mutation_prob or 1.0 / space.dim
        for key in ("generation", "next_id", "env_steps_total", "evaluations_total"):
            setattr(engine, key, int(meta[key]))
        engine.rng = np.random.Generator(np.random.PCG64())
        engine.rng.bit_generator.state = meta["rng_state"]
        with np.load(path.with_suffix(".npz")) as data:
            engine.rmp = data["rmp"].copy()
            groups = {"pop_": {}, "batch_": {}}
            for name in data.files:
                for prefix, group in groups.items():
                    if name.startswith(prefix):
                        group[name[len(prefix):]] = data[name].copy()
        engine.population = groups["pop_"] if meta["has_population"] else None
        engine.batch = groups["batch_"] if meta["has_batch"] else None
        engine._spare_genes = None
        return engine


def _atomic_write(path: Path, write) -> None:
    """Write through a temporary file in the same directory, fsync, then rename: never half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
