"""ROS-free, Metaworld-free core of A-MFEA-RL: unified space, operators, RMP, population, ask/tell engine."""

from .algorithm import AMFEA, EvalRequest, TellError
from .config import VARIANTS, AMFEAConfig
from .search import engine_class, load_engine, make_engine
from .space import UnifiedSpace
from .tasks import ACT_DIM, MT10, MT50, OBS_DIM, architecture, resolve_tasks

__all__ = [
    "ACT_DIM", "AMFEA", "AMFEAConfig", "EvalRequest", "MT10", "MT50", "OBS_DIM", "TellError", "UnifiedSpace",
    "VARIANTS", "architecture", "engine_class", "load_engine", "make_engine", "resolve_tasks",
]
