"""The ``learner`` settings section: evolution guided by a learned critic (beyond the paper; docs/algorithm.md
"Beyond the paper: evolution guided by a learned critic"). Plain data, no torch: :mod:`amfea_ros.settings` gathers
it with the other sections."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.config import check_fields, setting

LEARNERS = ("none", "td3")
"""``none``: the search alone; ``td3``: a TD3 agent per task trained on every training evaluation's transitions,
its actor offered to the task's search every generation."""


SYNCS = ("none", "centre")
REWARDS = ("env", "fitness")


@dataclass(frozen=True)
class LearnerSettings:
    """What guides the search besides its own samples."""

    learner: str = setting("none", "none: the search alone | td3: a TD3 agent per task (twin critics, an actor of "
                           "the task's network in its input frame) trained on the transitions of every training "
                           "evaluation; its actor is evaluated with each generation and, where it beats the "
                           "task's centre on the same goals, becomes the centre (needs search ars)",
                           choices=LEARNERS)
    learner_sync: str = setting("none", "none: each task's actor learns on from itself | centre: an actor whose "
                                "offer lost to its task's centre starts again from the centre's genes",
                                choices=SYNCS)
    learner_updates: int = setting(250, "gradient steps of every task's agent after each generation", low=0)
    learner_batch: int = setting(256, "transitions per task in a gradient step", low=1)
    learner_buffer_generations: int = setting(8, "the replay buffer holds the training transitions of this many "
                                              "latest generations (older ones are dropped, in the run folder too)",
                                              low=1)
    learner_hidden: int = setting(128, "width of the critics' two hidden layers", low=1)
    learner_lr: float = setting(3e-4, "Adam step size of actor and critics", low=0.0)
    learner_gamma: float = setting(0.99, "discount", low=0.0, high=1.0)
    learner_tau: float = setting(0.005, "Polyak rate of the target networks", low=0.0, high=1.0)
    learner_policy_noise: float = setting(0.2, "TD3 target-policy smoothing noise (action units)", low=0.0)
    learner_noise_clip: float = setting(0.5, "TD3 clip of that noise", low=0.0)
    learner_policy_delay: int = setting(2, "critic steps per actor step", low=1)
    learner_reward: str = setting("env", "what the critics learn to predict: env, the env's reward | fitness, each "
                                  "step's share of the search's fitness (with the progress fitness, the score's "
                                  "increase at the step; the shares of an episode sum to its fitness)",
                                  choices=REWARDS)
    learner_reward_scale: float = setting(0.1, "the factor of that reward in the critics' targets", low=0.0)
    learner_threads: int = setting(2, "torch CPU threads while the agents train (the evaluation workers wait "
                                   "then); fixed, so that a run stays deterministic on one machine", low=1,
                                   results=False)

    def __post_init__(self) -> None:
        check_fields(self)
