"""The progress fitness (``fitness progress``; beyond the paper, docs/algorithm.md "The progress fitness").

Metaworld's dense reward pays for being near the object at every step, so a policy that hovers above the puck
out-earns one that pushes it halfway; pick-place and peg-insert-side pay almost nothing until a grasp. The progress
score keeps the return as its lowest stage and stacks on it what the task reports of progress, each the best of the
episode (so one good moment counts, as Metaworld's success at any step does):

=========== ======================================================================= ======
term        what                                                                    weight
=========== ======================================================================= ======
shaping     the return over ``10 S`` (the paper's fitness, in [0, 1]: it pays approach) 1
grasp       ``info['grasp_success']`` at some step                                  1
place       the best ``info['in_place_reward']`` (a tolerance on the object's
            distance to its target, clipped to [0, 1])                              2
closed      the best share of the object's first distance to its target closed,
            ``1 - obj_to_target / obj_to_target at the first step`` (0 where that
            first distance is 0: door-open reports none)                            2
success     ``info['success']`` at some step                                        4
early       with success at step t (0-based): ``(S - t) / S``                       2
=========== ======================================================================= ======

so a score lies in [0, 12]. The episode ends at its first success, as Metaworld's evaluation does: what follows
cannot change the score. Every MT10 and MT50 task reports these five keys; what they measure is the task's own
(reach's object is the hand, drawer-close's grasp is always 1), and no rule here names a task.
"""

from __future__ import annotations

import math

WEIGHTS = {"shaping": 1.0, "grasp": 1.0, "place": 2.0, "closed": 2.0, "success": 4.0, "early": 2.0}
"""Each term's weight (the table above)."""

MAX_REWARD = 10.0
"""Metaworld v3's largest per-step reward: the return over ``MAX_REWARD * S`` lies in [0, 1]."""

KEYS = ("grasp_success", "in_place_reward", "obj_to_target", "success")
"""The ``info`` keys the score reads (with the reward)."""


def _unit(x: float) -> float:
    return 0.0 if not math.isfinite(x) else min(1.0, max(0.0, x))


class ProgressScore:
    """One episode's progress score, fed step by step: ``add(reward, info)`` after every step, ``value`` at the end.

    ``steps`` is S, the episode's length when it does not succeed."""

    __slots__ = ("steps", "total", "grasp", "place", "closed", "first_distance", "success_step", "ran")

    def __init__(self, steps: int) -> None:
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        self.steps = int(steps)
        self.total = 0.0
        self.grasp = 0.0
        self.place = 0.0
        self.closed = 0.0
        self.first_distance: float | None = None
        self.success_step: int | None = None
        self.ran = 0

    def add(self, reward: float, info: dict) -> bool:
        """One step's reward and info; True when the episode succeeded (it should end). The keys are checked at the
        first step (an env reports the same keys every step)."""
        if self.first_distance is None and (missing := [k for k in KEYS if k not in info]):
            raise KeyError(f"the progress fitness needs info keys {missing}: this env does not report them")
        self.total += float(reward)
        self.grasp = max(self.grasp, 1.0 if float(info["grasp_success"]) > 0 else 0.0)
        self.place = max(self.place, _unit(float(info["in_place_reward"])))
        distance = float(info["obj_to_target"])
        if self.first_distance is None:
            self.first_distance = distance
        if self.first_distance > 1e-9:
            self.closed = max(self.closed, _unit(1.0 - distance / self.first_distance))
        self.ran += 1
        if info["success"] and self.success_step is None:
            self.success_step = self.ran - 1
        return self.success_step is not None

    @property
    def terms(self) -> dict[str, float]:
        """Each term's value before its weight."""
        succeeded = self.success_step is not None
        return {"shaping": _unit(self.total / (MAX_REWARD * self.steps)), "grasp": self.grasp, "place": self.place,
                "closed": self.closed, "success": 1.0 if succeeded else 0.0,
                "early": (self.steps - self.success_step) / self.steps if succeeded else 0.0}

    @property
    def value(self) -> float:
        return sum(WEIGHTS[name] * term for name, term in self.terms.items())
