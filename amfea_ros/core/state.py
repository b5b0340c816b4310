"""The engine's state as typed objects, and their checkpoint (``<path>.npz`` arrays + ``<path>.json`` the rest).

Everything that decides the continuation of a run is here: the population, the offspring batch still being
evaluated, the RMP tensor, the counters and the state of the one random generator. Saving and loading it resumes a
run bit for bit.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

CHECKPOINT_FORMAT = 2
META_KEY = "_meta"
"""The checkpoint's meta (JSON, as bytes) inside its .npz."""


@dataclass
class Population:
    """Individuals with their fitness on their own task: row i is one individual (row order carries no meaning)."""

    genes: np.ndarray
    """(n, D) float32 unified genotypes (eq. 3)."""
    skill: np.ndarray
    """(n,) int64 skill factor tau: the task an individual is evaluated on."""
    ids: np.ndarray
    """(n,) int64 individual ids, unique over the run."""
    fitness: np.ndarray
    """(n,) float64 fitness on its own task (NaN until evaluated)."""
    success: np.ndarray
    """(n,) float64 fraction of its evaluation episodes that succeeded."""
    steps: np.ndarray
    """(n,) int64 env steps its evaluation took."""

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def copy(self) -> Population:
        return Population(**{f.name: getattr(self, f.name).copy() for f in fields(Population)})

    def members(self, task: int) -> np.ndarray:
        return np.flatnonzero(self.skill == task)


@dataclass
class Offspring(Population):
    """A batch being evaluated (the initial population, or Q of a generation) with its transfer bookkeeping."""

    told: np.ndarray
    """(n,) bool: its fitness has arrived."""
    ref_row: np.ndarray
    """(n,) int64 population row of the parent a crossed child is compared with for C+/C- (eq. 5); -1 otherwise."""
    helping: np.ndarray
    """(n,) int64 skill factor of the other parent of a crossed child; -1 for a mutation-only child."""
    mask: np.ndarray
    """(n, phi_sh) bool: the shared layers crossed to make it (eq. 4)."""
    source_row: np.ndarray
    """(n,) int64: -1 for a child; else this row evaluates population member ``source_row`` again, on this
    generation's goals (randomized goals: survivors and offspring are compared on the same goals)."""

    @classmethod
    def new(cls, genes: np.ndarray, skill: np.ndarray, first_id: int, *, layers: int = 0,
            **transfer: np.ndarray) -> Offspring:
        """A batch of ``genes`` with consecutive ids from ``first_id``, no fitness yet. ``transfer`` gives
        ``ref_row``, ``helping``, ``mask`` and ``source_row``; without it (the initial population) every individual
        is a new mutation-only one, with ``layers`` (phi_sh) columns of empty mask."""
        n = skill.size
        if not transfer:
            transfer = {"ref_row": np.full(n, -1, dtype=np.int64), "helping": np.full(n, -1, dtype=np.int64),
                        "mask": np.zeros((n, layers), dtype=bool), "source_row": np.full(n, -1, dtype=np.int64)}
        return cls(genes=genes, skill=skill.astype(np.int64), ids=np.arange(first_id, first_id + n, dtype=np.int64),
                   fitness=np.full(n, np.nan), success=np.zeros(n), steps=np.zeros(n, dtype=np.int64),
                   told=np.zeros(n, dtype=bool), **transfer)

    def children(self) -> Population:
        """The new individuals of the batch (all rows but the re-evaluations), as a population: views of the batch's
        arrays where they are its first rows (as breeding lays them out), so no genotype is copied."""
        if not np.any(self.source_row >= 0):
            return self
        rows = np.flatnonzero(self.source_row < 0)
        if rows.size == 0 or rows[-1] == rows.size - 1:  # rows 0..m-1
            rows = slice(0, rows.size)
        return Population(**{f.name: getattr(self, f.name)[rows] for f in fields(Population)})

    def indices(self, ids: np.ndarray) -> np.ndarray:
        """Positions of ``ids`` in this batch (-1 where absent). Batch ids are consecutive."""
        pos = np.asarray(ids) - int(self.ids[0])
        return np.where((pos >= 0) & (pos < self.ids.size), pos, -1)


@dataclass
class EngineState:
    """Where a run stands."""

    rng: np.random.Generator
    """The one random generator every draw comes from."""
    rmp: np.ndarray
    """(K, K, phi_sh) the RMP tensor (eq. 4)."""
    generation: int = 0
    next_id: int = 0
    env_steps_total: int = 0
    evaluations_total: int = 0
    population: Population | None = None
    """P, once the initial population is evaluated."""
    batch: Offspring | None = None
    """The individuals being evaluated (None between a completed generation and the next ask)."""
    deployed: dict[int, int] = field(default_factory=dict)
    """Task -> id of the member chosen by validation as its deployed policy (empty: the best by fitness)."""
    search: dict[str, np.ndarray] = field(default_factory=dict)
    """The search distribution's arrays, by name (an evolution strategy's means and bookkeeping; empty for the GA)."""

    def save(self, path: str | os.PathLike, meta: dict) -> Path:
        """Write the state and ``meta`` (what rebuilds the engine around it) atomically; returns ``path``."""
        path = Path(path)
        arrays = {"rmp": self.rmp}
        for prefix, group in (("pop_", self.population), ("batch_", self.batch)):
            for key, value in (group.arrays() if group is not None else {}).items():
                arrays[prefix + key] = value
        arrays.update({"search_" + key: value for key, value in self.search.items()})
        meta = {
            "format": CHECKPOINT_FORMAT, **meta,
            **{key: getattr(self, key) for key in ("generation", "next_id", "env_steps_total", "evaluations_total")},
            "has_population": self.population is not None, "has_batch": self.batch is not None,
            "deployed": {str(task): individual for task, individual in self.deployed.items()},
            "rng_state": self.rng.bit_generator.state,
        }
        text = json.dumps(meta, indent=1)
        # The .npz, with the meta inside, is the commit point: a kill between the two renames leaves a whole new
        # checkpoint and a stale .json, which load() ignores (the .json is a readable copy).
        arrays[META_KEY] = np.frombuffer(text.encode(), dtype=np.uint8)
        atomic_write(path.with_suffix(".npz"), lambda f: np.savez(f, **arrays))
        atomic_write(path.with_suffix(".json"), lambda f: f.write(text.encode()))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> tuple[EngineState, dict]:
        """The state written by :meth:`save` and its ``meta``."""
        path = Path(path)
        with np.load(path.with_suffix(".npz")) as data:
            embedded = data[META_KEY].tobytes().decode() if META_KEY in data.files else None
        meta = json.loads(embedded if embedded is not None else path.with_suffix(".json").read_text())
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: checkpoint format {meta.get('format')}, expected {CHECKPOINT_FORMAT}")
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = meta["rng_state"]
        with np.load(path.with_suffix(".npz")) as data:
            groups = {"pop_": {}, "batch_": {}, "search_": {}}
            for name in data.files:
                if name == META_KEY:
                    continue
                for prefix, group in groups.items():
                    if name.startswith(prefix):
                        group[name[len(prefix):]] = data[name].copy()
            state = cls(rng=rng, rmp=data["rmp"].copy(),
                        **{key: int(meta[key]) for key in ("generation", "next_id", "env_steps_total",
                                                          "evaluations_total")})
        state.population = Population(**groups["pop_"]) if meta["has_population"] else None
        state.batch = Offspring(**groups["batch_"]) if meta["has_batch"] else None
        state.search = groups["search_"]
        state.deployed = {int(task): int(individual) for task, individual in meta.get("deployed", {}).items()}
        return state, meta


_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write(path: Path, write) -> None:
    """Write through a temporary file in the same directory, fsync, then rename: never half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)  # what open() would have made, not mkstemp's 0600
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
