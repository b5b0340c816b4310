"""A fresh run's engine from its settings: the unified space of its tasks, with the input frame and the input
ranges measured by rollouts in the task's scenes where ``obs_norm`` is ``rollout``."""

from __future__ import annotations

from ..core import AMFEA, UnifiedSpace, architecture, make_engine
from ..settings import RANDOMIZED_GOALS, Settings
from .normaliser import relative_frame, rollout_normaliser


def new_engine(settings: Settings) -> AMFEA:
    """The engine of a fresh run of ``settings``. With randomized goals the survivors are evaluated again with every
    generation's offspring, on the same goals (common random numbers; docs/algorithm.md), unless
    ``reevaluate_survivors`` is off."""
    tasks = settings.run.task_list
    frame = relative_frame() if settings.space.input_frame == "relative" else None
    normalisers = None
    if settings.space.obs_norm == "rollout":
        by_name = {t: rollout_normaliser(t, settings.evaluation.steps, settings.run.seed, frame) for t in set(tasks)}
        normalisers = [by_name[t] for t in tasks]  # twins share a task's ranges: measured once
    architectures = [architecture(t, settings.space.hidden) for t in tasks]
    space = UnifiedSpace(architectures, shared_layers=settings.space.shared_layers, input_normalisers=normalisers,
                         input_frames=None if frame is None else [frame] * len(tasks))
    ev = settings.evaluation
    reevaluate = ev.goals in RANDOMIZED_GOALS and ev.reevaluate_survivors
    return make_engine(space, settings.algorithm, seed=settings.run.seed, task_names=tasks, reevaluate=reevaluate)
