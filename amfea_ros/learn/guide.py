"""Evolution guided by a learned critic (``learner`` ``td3``): what connects the agents to a run.

Every generation, in the order the runner follows (:func:`amfea_ros.runner.evolve`):

1. the training jobs ask for their transitions (:meth:`CriticGuide.wants`); each result's transitions are kept by
   individual as they arrive, in any order (:meth:`CriticGuide.add`);
2. once the engine has completed the generation, they become the buffer's chunk of that generation (ordered by
   individual id), the agents take ``learner_updates`` gradient steps on the buffer, and every task's actor is
   offered to its search as a genotype for the next batch (:meth:`CriticGuide.after_generation`);
3. with the engine's checkpoint, the agents' state (networks, optimisers, both generators, the transitions of a
   batch not yet complete) is saved for the generation; a resumed run loads that and the buffer's chunks of its
   window, and continues bit for bit. A stop while the agents train takes no checkpoint (the previous one stays,
   and the run resumes from it).

The engine stays free of torch: it sees an offer, a genotype like any other.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..envs.rollout import SCALARS, TRANSITION_KEYS
from .replay import ReplayBuffer

AGENT = "agents_g{:06d}.pt"


def check_learner(settings, *, over_ros: bool = False) -> None:
    """ValueError where the ``learner`` settings cannot guide this run's search (``over_ros``: an evolver node's)."""
    if settings.learner.learner == "none":
        return
    if over_ros:
        raise ValueError(f"learner {settings.learner.learner} runs in the runner (python -m amfea_ros.runner) only: "
                         "the evaluator nodes' results carry no transitions")
    if settings.algorithm.search != "ars":
        raise ValueError(f"learner {settings.learner.learner} needs search ars (it offers its actor to a task's "
                         f"search distribution), got search {settings.algorithm.search}")
    if settings.space.activation == "phase":
        raise ValueError(f"learner {settings.learner.learner} trains networks: its actors cannot be phase-structured "
                         "policies (activation phase)")


class CriticGuide:
    """The TD3 agents of a run, their replay buffer and their files under ``folder`` (``<run>/learner``)."""

    def __init__(self, engine, settings, folder: Path) -> None:
        from .td3 import TaskTD3  # (torch: only a run with a learner needs it)

        check_learner(settings)
        self.settings, self.folder = settings.learner, Path(folder)
        self.threads = settings.learner.learner_threads
        self.buffer = ReplayBuffer(engine.num_tasks, self.settings.learner_buffer_generations)
        seed = int(np.random.SeedSequence([settings.run.seed, 0x7D3]).generate_state(1)[0])
        self.rng = np.random.Generator(np.random.PCG64(seed))
        with self._threads():
            self.agents = TaskTD3(engine.space, settings.space.activation, engine.means, self.settings, seed)
        self._pending: dict[int, tuple[int, dict[str, np.ndarray]]] = {}
        self.chunks_through = -1  # the last generation whose transitions are in the buffer
        self.busy = False  # between a generation's transitions and its offers: no checkpoint can be taken then

    def _threads(self):
        import contextlib

        import torch

        @contextlib.contextmanager
        def fixed():  # fixed threads and deterministic kernels while the agents work, as the caller had them after
            before, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
            torch.set_num_threads(self.threads)
            torch.use_deterministic_algorithms(True)
            try:
                yield
            finally:
                torch.set_num_threads(before)
                torch.use_deterministic_algorithms(deterministic)

        return fixed()

    # -- a generation ---------------------------------------------------------------------------------------------
    @staticmethod
    def wants() -> bool:
        return True

    def add(self, individual: int, task: int, transitions: dict[str, np.ndarray] | None) -> None:
        """The transitions of one training evaluation (None: a fault, none)."""
        if transitions is not None:
            self._pending[int(individual)] = (int(task), transitions)

    def after_generation(self, engine, record: dict) -> dict:
        """The generation's (``record``'s) transitions into the buffer (and its chunk file), the agents' updates,
        and each task's actor offered for the next batch. Returns what goes into the generation's record."""
        generation = record["generation"]
        start = time.perf_counter()
        self.busy = True
        per_task = [{key: [] for key in TRANSITION_KEYS} for _ in range(engine.num_tasks)]
        for individual in sorted(self._pending):
            task, tr = self._pending[individual]
            for key in TRANSITION_KEYS:
                per_task[task][key].append(tr[key])
        self._pending = {}
        chunk = [{key: np.concatenate(v[key]) if v[key] else np.zeros((0,) if key in SCALARS else
                                                                        (0, self.agents.arch[-1] if key == "action"
                                                                         else self.agents.arch[0]), np.float32)
                  for key in TRANSITION_KEYS} for v in per_task]
        if self.settings.learner_sync == "centre" and "offered_became_centre" in record:
            lost = [k for k, (fit, won) in enumerate(zip(record["offered_fitness"], record["offered_became_centre"]))
                    if fit is not None and not won]
            self.agents.set_actors(engine.means, lost)
        self.buffer.add(generation, chunk)
        self.buffer.write_chunk(self.folder, generation)
        self.chunks_through = generation
        losses = []
        if np.all(self.buffer.sizes() > 0):
            with self._threads():
                for _ in range(self.settings.learner_updates):
                    losses.append(self.agents.update(self.buffer.sample(self.rng, self.settings.learner_batch)))
        for k in range(engine.num_tasks if not engine.done else 0):  # (a finished run may be extended: it learns)
            engine.offer(k, self.agents.actor_genes(k, engine.means[k]))
        self.busy = False
        critic = [x["critic_loss"] for x in losses]
        return {"learner_time": time.perf_counter() - start, "learner_updates_total": self.agents.updates,
                "learner_buffer": self.buffer.sizes().tolist(),
                "learner_critic_loss": float(np.mean(critic)) if critic else None}

    # -- checkpoint -----------------------------------------------------------------------------------------------
    def save(self, generation: int) -> Path:
        """The agents' state for ``generation`` (before the engine's checkpoint of it, which commits both); files
        no checkpoint needs any more are removed."""
        import torch

        path = self.folder / AGENT.format(generation)
        tmp = path.with_name(path.name + ".tmp")
        if self.busy:
            raise RuntimeError("the learner is between a generation's transitions and its offers")
        self.folder.mkdir(parents=True, exist_ok=True)
        torch.save({"agents": self.agents.state_dict(), "rng": self.rng.bit_generator.state,
                    "generation": int(generation), "chunks_through": self.chunks_through,
                    "pending": self._pending}, tmp)
        tmp.replace(path)
        return path

    def prune(self, generation: int) -> None:
        """After the engine's checkpoint of ``generation``: the agents' files of earlier generations and the chunks
        outside its buffer go."""
        for old in self.folder.glob("agents_g*.pt"):
            if old.name != AGENT.format(generation):
                old.unlink(missing_ok=True)
        self.buffer.prune(self.folder, self.chunks_through)

    def load(self, generation: int) -> None:
        """The state saved with the checkpoint of ``generation`` (FileNotFoundError where it is missing)."""
        import torch

        path = self.folder / AGENT.format(generation)
        if not path.exists():
            raise FileNotFoundError(f"the learner's state of generation {generation} is missing: {path}")
        state = torch.load(path, weights_only=False)
        self.agents.load_state_dict(state["agents"])
        self.rng.bit_generator.state = state["rng"]
        self._pending = state["pending"]
        self.chunks_through = int(state["chunks_through"])
        if self.chunks_through >= 0:
            self.buffer.load(self.folder, self.chunks_through)
