"""The replay buffer of a run: every task's training transitions of the latest generations, bounded by generations.

A generation's transitions form one *chunk* (per task, the arrays of ``envs.rollout.TRANSITION_KEYS``, ordered by
individual id, so that the order results arrived in changes nothing). The buffer keeps the chunks of its
``generations`` latest generations; a chunk is written to the run folder once, when its generation completes
(``transitions_g<generation>.npz``), and removed once no checkpoint needs it, so a resumed run rebuilds exactly the
buffer its checkpoint had. Held-out and validation episodes never enter it: only training evaluations are recorded.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..envs.rollout import TRANSITION_KEYS

CHUNK = re.compile(r"transitions_g(\d+)\.npz")


class ReplayBuffer:
    """Transitions of ``num_tasks`` tasks, the chunks of the last ``generations`` generations."""

    def __init__(self, num_tasks: int, generations: int) -> None:
        if num_tasks < 1 or generations < 1:
            raise ValueError(f"need num_tasks >= 1 and generations >= 1, got {num_tasks}, {generations}")
        self.num_tasks, self.generations = int(num_tasks), int(generations)
        self.chunks: dict[int, list[dict[str, np.ndarray]]] = {}
        self._views: list[dict[str, np.ndarray]] | None = None

    # -- contents -------------------------------------------------------------------------------------------------
    def add(self, generation: int, per_task: list[dict[str, np.ndarray]]) -> None:
        """The chunk of ``generation``: one dict of arrays per task (empty arrays where a task has none); chunks
        older than the window are dropped."""
        if len(per_task) != self.num_tasks:
            raise ValueError(f"a chunk needs {self.num_tasks} tasks, got {len(per_task)}")
        self.chunks[int(generation)] = [{key: np.asarray(t[key], dtype=np.float32) for key in TRANSITION_KEYS}
                                        for t in per_task]
        for old in [g for g in self.chunks if g <= generation - self.generations]:
            del self.chunks[old]
        self._views = None

    def sizes(self) -> np.ndarray:
        """(K,) transitions held per task."""
        return np.asarray([v["reward"].size for v in self.views()], dtype=np.int64)

    def views(self) -> list[dict[str, np.ndarray]]:
        """Per task, its transitions of every held chunk concatenated (oldest first)."""
        if self._views is None:
            order = sorted(self.chunks)
            self._views = [{key: np.concatenate([self.chunks[g][k][key] for g in order]) if order else
                            np.zeros((0,), np.float32) for key in TRANSITION_KEYS} for k in range(self.num_tasks)]
        return self._views

    def sample(self, rng: np.random.Generator, batch: int) -> dict[str, np.ndarray]:
        """``batch`` transitions of every task, uniformly with replacement: arrays ``(K, batch, ...)``. Every task
        must hold some."""
        views = self.views()
        out = {key: [] for key in TRANSITION_KEYS}
        for view in views:
            n = view["reward"].size
            if n == 0:
                raise ValueError("a task holds no transitions")
            rows = rng.integers(n, size=batch)
            for key in TRANSITION_KEYS:
                out[key].append(view[key][rows])
        return {key: np.stack(arrays) for key, arrays in out.items()}

    # -- the run folder -------------------------------------------------------------------------------------------
    @staticmethod
    def chunk_path(folder: Path, generation: int) -> Path:
        return Path(folder) / f"transitions_g{int(generation):06d}.npz"

    def write_chunk(self, folder: Path, generation: int) -> Path:
        """The chunk of ``generation`` into ``folder``, atomically."""
        path = self.chunk_path(folder, generation)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f"{key}_{k}": t[key] for k, t in enumerate(self.chunks[int(generation)]) for key in TRANSITION_KEYS}
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        return path

    def load(self, folder: Path, generation: int) -> None:
        """The buffer as it stood once ``generation`` was added: the chunks of its window, from ``folder``
        (FileNotFoundError naming the missing one)."""
        self.chunks, self._views = {}, None
        for g in range(max(0, generation - self.generations + 1), generation + 1):
            path = self.chunk_path(folder, g)
            if not path.exists():
                raise FileNotFoundError(f"the replay buffer's chunk of generation {g} is missing: {path}")
            with np.load(path) as data:
                self.chunks[g] = [{key: data[f"{key}_{k}"] for key in TRANSITION_KEYS} for k in range(self.num_tasks)]

    def prune(self, folder: Path, generation: int) -> None:
        """Remove the chunk files that the buffer of ``generation`` (just checkpointed) no longer holds."""
        for path in Path(folder).glob("transitions_g*.npz"):
            match = CHUNK.fullmatch(path.name)
            if match and int(match[1]) <= generation - self.generations:
                path.unlink(missing_ok=True)
