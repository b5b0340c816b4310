"""Held-out success: a policy judged by Metaworld's own evaluation protocol, on goals training never uses.

The protocol is ``metaworld.evaluation.evaluation(agent, envs, num_episodes)`` itself: Metaworld's vector env of the
task list, each env drawing one of its 50 pre-generated goals at every reset, 500-step episodes that end at the
first success, success counted per episode, ``num_episodes`` (50 by default) per task.

- A task list that is a Metaworld suite (MT10, MT50, in any order, no repeats) uses ``Meta-World/<suite>``;
- any other list (twins, single tasks, subsets) uses ``Meta-World/custom-mt-envs`` with ``envs_list`` = the list,
  where env k is seeded ``seed + k`` (so twins get different goal sets).

Each task is evaluated on its own, as env k of that vector env built alone (:func:`held_out_env`), so the K tasks
run in parallel; a vector env's envs never interact, so the result is the one the whole vector env gives
(``tests/test_held_out.py`` checks this against ``gym.make_vec`` + ``evaluation`` directly). Training goals are drawn
by the env's own seeded generator (:func:`.metaworld_env.seed_goal`) from seeds of the run, a different stream from
the one that made these 50 goals, so training never sees them (checked by a test).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.tasks import MT10, MT50
from ..policy import make_policy

SUITES = {"MT10": MT10, "MT50": MT50}


def protocol(tasks: Sequence[str]) -> str:
    """``MT10`` / ``MT50`` when ``tasks`` is that suite (any order, no repeats), else ``custom``."""
    for name, suite in SUITES.items():
        if len(tasks) == len(suite) and set(tasks) == set(suite):
            return name
    return "custom"


def env_seed(tasks: Sequence[str], index: int, seed: int) -> int:
    """The seed Metaworld's vector env of ``tasks`` gives env ``index``: ``seed`` for a suite, ``seed + index`` for
    custom-mt-envs."""
    return seed if protocol(tasks) != "custom" else seed + index


def held_out_env(protocol_name: str, task_name: str, seed: int, *, fast: bool = True, render: dict | None = None):
    """One env of Metaworld's vector env of a protocol (``MT10``, ``MT50``, ``custom``), alone, as a one-env vector
    env; ``seed`` is that env's own seed (:func:`env_seed`). ``fast``: the task class with fast stepping
    (:mod:`.fast`, bit-identical results: ``tests/test_held_out.py``); false: exactly Metaworld's own classes.
    ``render``: Metaworld's rendering arguments (:mod:`amfea_ros.video`)."""
    import gymnasium as gym
    import metaworld  # noqa: F401  (registers the Meta-World/* ids with gymnasium)

    from .metaworld_env import custom_task_env, suite_task_env

    if seed < 1:
        raise ValueError(f"held-out seed must be >= 1 (Metaworld treats seed 0 as unseeded), got {seed}")
    if protocol_name == "custom":
        # custom-mt-envs seeds env k with seed + k: a one-task list with that seed builds exactly that env.
        env = custom_task_env(task_name, seed, fast=fast, render=render)
    elif protocol_name in SUITES:
        env = suite_task_env(protocol_name, task_name, seed, fast=fast, render=render)
    else:
        raise ValueError(f"unknown held-out protocol {protocol_name!r}; expected MT10, MT50 or custom")
    return gym.vector.SyncVectorEnv([lambda: env], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


class PolicyAgent:
    """Metaworld's evaluation agent (``eval_action``, ``reset``) for one policy per env of a vector env."""

    def __init__(self, policies: Sequence, tick=None) -> None:
        self.policies = list(policies)
        self.steps = 0
        self.tick = tick

    def eval_action(self, observations: np.ndarray) -> np.ndarray:
        self.steps += len(observations)
        if self.tick is not None:
            self.tick()
        return np.stack([np.asarray(p(o), dtype=np.float64) for p, o in zip(self.policies, observations)])

    def reset(self, env_mask: np.ndarray) -> None:  # our policies keep no state between steps
        pass


@dataclass(frozen=True)
class HeldOutResult:
    success: float
    """Fraction of the episodes that succeeded."""
    mean_return: float
    episodes: int
    steps: int
    seconds: float


def evaluate_policy(policy, protocol_name: str, task_name: str, seed: int, episodes: int,
                    tick=None, *, fast: bool = True) -> HeldOutResult:
    """Metaworld's evaluation of ``policy`` (a callable obs -> action) on one env of a protocol (see
    :func:`held_out_env`). ``tick()`` is called every step (an evaluator node keeps its heartbeat going)."""
    from metaworld.evaluation import evaluation

    start = time.perf_counter()
    envs = held_out_env(protocol_name, task_name, seed, fast=fast)
    try:
        agent = PolicyAgent([policy], tick)
        success, mean_return, _, _ = evaluation(agent, envs, num_episodes=episodes)
    finally:
        envs.close()
    # evaluation() steps until every env has `episodes` episodes; with one env that is exactly its episodes.
    return HeldOutResult(float(success), float(mean_return), episodes, agent.steps, time.perf_counter() - start)


def scripted_policy(task_name: str):
    """Metaworld's scripted expert for ``task_name`` (``metaworld.policies``): the reference a policy is held to."""
    from metaworld.policies import ENV_POLICY_MAP

    return ENV_POLICY_MAP[task_name]().get_action


@dataclass(frozen=True)
class HeldOutJob:
    """One task's policy to judge on held-out goals; ``key`` comes back with the result. ``params`` None judges
    Metaworld's scripted expert instead (the reference)."""

    key: int
    protocol: str
    """``MT10``, ``MT50`` or ``custom`` (:func:`protocol` of the run's task list)."""
    task: str
    seed: int
    """The env's own seed (:func:`env_seed`)."""
    architecture: tuple[int, ...]
    params: np.ndarray | None
    activation: str
    episodes: int
    fast: bool = True
    """Step the env through :mod:`.fast` (bit-identical results); false: Metaworld's own classes."""
    index: int = 0
    """The task's index in the run's task list (what a lease says it is about; ``key`` is the job's own)."""

    @classmethod
    def of(cls, key: int, tasks: Sequence[str], index: int, seed: int, architecture, params, activation: str,
           episodes: int, *, fast: bool = True) -> HeldOutJob:
        """Task ``index`` of the list ``tasks`` judged as env ``index`` of Metaworld's vector env of the list."""
        return cls(key, protocol(tasks), tasks[index], env_seed(tasks, index, seed), tuple(architecture), params,
                   activation, episodes, fast, index)

    def run(self, tick=None) -> HeldOutResult:
        policy = (scripted_policy(self.task) if self.params is None
                  else make_policy(self.architecture, self.params, self.activation))
        return evaluate_policy(policy, self.protocol, self.task, self.seed, self.episodes, tick, fast=self.fast)


def summarize(tasks: Sequence[str], results: dict[int, HeldOutResult]) -> dict:
    """The run-log / summary fields of one held-out evaluation of every task."""
    per_task = [results[k].success for k in range(len(tasks))]
    return {"held_out_success": float(np.mean(per_task)), "held_out_success_per_task": per_task,
            "held_out_episodes": results[0].episodes,
            "held_out_env_steps": int(sum(r.steps for r in results.values()))}
