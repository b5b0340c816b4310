"""Separable CMA-ES per task inside the multifactorial frame (``search`` ``cma``; beyond the paper,
docs/algorithm.md).

The same frame as :mod:`.es` (a centre, samples, the RMP-gated transfer candidates, the archive, re-evaluation):
only the samples and the move of the distribution differ. Each task keeps a diagonal-covariance CMA-ES of pycma
(``CMA_diagonal``: sep-CMA-ES, Ros and Hansen 2008, linear in the genome's size), started at the task's mean with
step ``es_noise`` in parameter units and ``2 es_directions`` samples a generation (the evaluations of ARS's
``es_directions`` pairs). A generation asks each strategy for its samples and tells it their returns; the mean it
moves to is the task's centre, and a transfer candidate that beat the centre gives it its masked layers, as under
``ars`` (pycma's mean is set to the result before the next ask).

Each strategy draws its normal numbers from a generator of its own, seeded from the engine's generator; the
strategies, generators included, are pickled into the checkpoint (``search_cma``) after every ask and every tell, so
that a resumed run continues bit for bit. Unpickling accepts only the classes of pycma, NumPy and this module.
"""

from __future__ import annotations

import io
import pickle

import numpy as np

from .es import PLUS, ESEngine
from .state import EngineState, Offspring


class _Normal:
    """The standard normal draws of one strategy (pycma's ``randn`` option), from a generator pickled with it."""

    def __init__(self, seed: int) -> None:
        self.generator = np.random.Generator(np.random.PCG64(seed))

    def __call__(self, *shape: int) -> np.ndarray:
        return self.generator.standard_normal(shape)


_SAFE_BUILTINS = frozenset({"dict", "list", "tuple", "set", "frozenset", "slice", "range", "complex", "float",
                            "int", "bool", "str", "bytes", "bytearray", "object"})


class _Unpickler(pickle.Unpickler):
    """Strategies back from a checkpoint: only pycma's, NumPy's and this module's classes may be named in it."""

    def find_class(self, module: str, name: str):
        top = module.split(".")[0]
        if (top in ("cma", "numpy") or module in (__name__, "collections", "copyreg")
                or (module == "builtins" and name in _SAFE_BUILTINS)):
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"a checkpoint's CMA-ES state names {module}.{name}, which is not pycma's")


_CLOCKS = ("timer", "logger")
"""What of a strategy is wall-clock bookkeeping (its timer, its data logger's timers), left out of the checkpoint so
that two equal runs have equal checkpoints; a loaded strategy gets fresh ones."""


def _dump(strategies: list) -> np.ndarray:
    kept = [{name: s.__dict__.pop(name) for name in _CLOCKS if name in s.__dict__} for s in strategies]
    try:
        data = pickle.dumps(strategies, protocol=pickle.HIGHEST_PROTOCOL)
    finally:
        for strategy, clocks in zip(strategies, kept):
            strategy.__dict__.update(clocks)
    return np.frombuffer(data, dtype=np.uint8).copy()


def _load(data: np.ndarray) -> list:
    from cma.utilities.utils import ElapsedWCTime

    strategies = _Unpickler(io.BytesIO(data.tobytes())).load()
    for strategy in strategies:
        strategy.timer, strategy.logger = ElapsedWCTime(), None
    return strategies


class CMAEngine(ESEngine):
    """:class:`ESEngine` with a separable CMA-ES of pycma per task in place of ARS's antithetic pairs and update."""

    def _initial_state(self, rng: np.random.Generator) -> EngineState:
        import cma

        state = super()._initial_state(rng)
        cfg = self.config
        sigma = cfg.es_noise * self._gene_per_param
        options = {"popsize": 2 * cfg.es_directions, "CMA_diagonal": True, "CMA_mirrors": 0, "verbose": -9,
                   "verb_log": 0, "verb_disp": 0, "bounds": [None, None]}
        strategies = [cma.CMAEvolutionStrategy(state.search["mean"][k].copy(), sigma,
                                               {**options, "randn": _Normal(int(rng.integers(2**63)))})
                      for k in range(self.num_tasks)]
        state.search["cma"] = _dump(strategies)
        return state

    def _strategies(self) -> list:
        """The strategies, from their checkpointed bytes every time: a step of a run and the same step of a resumed
        run start from the same bytes, so they end with the same bytes."""
        return _load(self.state.search["cma"])

    def _store(self, strategies: list) -> None:
        self.state.search["cma"] = _dump(strategies)

    def directions(self) -> np.ndarray:
        """(K,) samples per task over two (a strategy's population is fixed: equal shares always)."""
        return np.full(self.num_tasks, self.config.es_directions, dtype=np.int64)

    def _es_batch(self, rng: np.random.Generator) -> Offspring:
        strategies = self._strategies()
        self._asking = [np.asarray(s.ask(), dtype=np.float64) for s in strategies]
        batch = super()._es_batch(rng)
        self.state.search["asked"] = np.stack(self._asking)
        del self._asking
        self._store(strategies)
        return batch

    def _samples(self, task: int, mean: np.ndarray, steps: np.ndarray, first: int):
        """The strategy's own samples (asked in :meth:`_es_batch`), each a direction of its own."""
        del mean, steps
        for i, genes in enumerate(self._asking[task]):
            yield genes, PLUS, 2 * first + i

    def _update_distributions(self, batch: Offspring, role: np.ndarray, direction: np.ndarray) -> None:
        """Each strategy told its samples' returns (pycma minimises: the negated fitness); its mean is the centre."""
        search, strategies = self.state.search, self._strategies()
        for k, strategy in enumerate(strategies):
            rows = np.flatnonzero((batch.skill == k) & (role == PLUS))
            rows = rows[np.argsort(direction[rows], kind="stable")]  # in the order asked
            strategy.tell(list(search["asked"][k]), list(-batch.fitness[rows].astype(np.float64)))
            search["mean"][k] = strategy.mean
        self._store(strategies)

    def _move_means(self, batch: Offspring, role: np.ndarray, direction: np.ndarray) -> None:
        super()._move_means(batch, role, direction)
        strategies = self._strategies()
        for k, strategy in enumerate(strategies):  # the transfer's layers and the box, into the next ask
            strategy.mean = self.state.search["mean"][k].copy()
        self._store(strategies)

    @property
    def step_sizes(self) -> np.ndarray:
        """(K,) every strategy's overall step size sigma, in gene units."""
        return np.asarray([s.sigma for s in self._strategies()])
