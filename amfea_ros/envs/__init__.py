"""Metaworld evaluation: scenes with fixed or randomized goals, rollouts and fitness, a worker pool."""

from .held_out import HeldOutJob, HeldOutResult
from .pool import EvalJob, EvaluatorPool
from .rollout import FAULT_FITNESS, EvalResult, EvalSettings, TaskEvaluator

__all__ = ["FAULT_FITNESS", "EvalJob", "EvalResult", "EvalSettings", "EvaluatorPool", "HeldOutJob", "HeldOutResult",
           "TaskEvaluator"]
