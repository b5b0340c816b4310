"""The engine of each search (``search``): the paper's genetic search (:class:`.algorithm.AMFEA`), or an evolution
strategy per task in the same multifactorial frame (:mod:`.es`, :mod:`.cma_es`); a fresh one, or one rebuilt from
a checkpoint. The engines import nothing of this module, so the choice among them is made above them."""

from __future__ import annotations

import os

from .algorithm import AMFEA
from .cma_es import CMAEngine
from .config import AMFEAConfig
from .es import ESEngine
from .space import UnifiedSpace
from .state import EngineState

ENGINES: dict[str, type[AMFEA]] = {"ga": AMFEA, "ars": ESEngine, "cma": CMAEngine}
"""The engine class of each ``search``."""


def engine_class(config: AMFEAConfig) -> type[AMFEA]:
    """The engine of ``config.search``."""
    return ENGINES[config.search]


def make_engine(space: UnifiedSpace, config: AMFEAConfig, **kwargs) -> AMFEA:
    """A fresh engine of ``config.search`` (keyword arguments as :class:`AMFEA`'s)."""
    return engine_class(config)(space, config, **kwargs)


def load_engine(path: str | os.PathLike) -> AMFEA:
    """Rebuild an engine from :meth:`AMFEA.save` output, of the search it ran; it continues exactly where the saved
    one stood."""
    state, meta = EngineState.load(path)
    s = meta["space"]
    space = UnifiedSpace(s["architectures"], shared_layers=s["shared_layers"],
                         gene_bounds=tuple(s["gene_bounds"]), weight_bounds=tuple(s["weight_bounds"]),
                         input_normalisers=s.get("input_normalisers"), input_frames=s.get("input_frames"))
    config = AMFEAConfig.from_dict(meta["config"])
    return engine_class(config)(space, config, seed=meta["seed"], task_names=meta["task_names"],
                                reevaluate=meta["reevaluate"], state=state)
