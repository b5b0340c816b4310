"""Metaworld 3.1.1 scenes for evaluation: MT-style envs (goal visible), fixed or per-episode randomized goals.

This module is the one place outside :mod:`.fast` (which subclasses the task classes) that touches Metaworld's
private attributes: how a task is configured without a benchmark object, how a goal is drawn, frozen and read.

Goals are drawn the way Metaworld draws them (``_get_state_rand_vec`` inside ``reset``, which also rejects
invalid layouts), from the env's own seeded generator, so a (task, seed) pair always gives the same goal.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..settings import GOAL_MODES

__all__ = ["GOAL_MODES", "episode_seeds", "freeze_goal", "goal_position", "goal_seed", "make_env", "seed_goal"]


def goal_seed(run_seed: int, task_name: str) -> int:
    """The seed of ``task_name``'s fixed goal. It depends on the name, not the position: twin tasks share a goal."""
    return int(np.random.SeedSequence([int(run_seed), zlib.crc32(task_name.encode())]).generate_state(1)[0])


def episode_seeds(run_seed: int, generation: int, episodes: int) -> list[int]:
    """Goal seeds of a generation's E episodes in randomized-goal mode (common to all individuals of it)."""
    state = np.random.SeedSequence([int(run_seed), int(generation), 7]).generate_state(episodes)
    return [int(s) for s in state]


def make_env(task_name: str, *, max_steps: int = 500, fast: bool = True):
    """A raw Metaworld v3 env of ``task_name`` configured as in the MT benchmarks (goal in the observation).

    ``fast`` gives the same task class with its hot Python replaced (:mod:`.fast`, bit-identical results);
    ``fast=False`` the stock class.
    """
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS, ML1_ARGS_KWARGS

    if task_name not in ALL_V3_ENVIRONMENTS:
        raise ValueError(f"unknown Metaworld task {task_name!r}")
    cls = ALL_V3_ENVIRONMENTS[task_name]
    if fast:
        from .fast import fast_class

        cls = fast_class(cls)
    env = cls()
    kwargs = dict(ML1_ARGS_KWARGS[task_name]["kwargs"])
    kwargs.pop("task_id", None)
    env._set_task_inner(**kwargs)
    env._set_task_called = True
    if env._partially_observable:
        env._partially_observable = False
        del env.sawyer_observation_space  # a cached_property that depends on observability
    if max_steps > env.max_path_length:
        env.max_path_length = int(max_steps)
    return env


def seed_goal(env, seed: int, *, freeze: bool = True) -> np.ndarray:
    """Draw a goal from ``seed`` with a real reset; ``freeze`` keeps it for every later reset. Returns the vector.

    Episodes then start with ``env.reset()``, which rebuilds the same scene from the frozen vector."""
    env._freeze_rand_vec = False
    env.seeded_rand_vec = True
    env.seed(int(seed))
    env.reset()
    if freeze:
        env._freeze_rand_vec = True
    return np.array(env._last_rand_vec)


def freeze_goal(env, vector: np.ndarray) -> None:
    """Make every later reset rebuild the scene of a goal vector returned by :func:`seed_goal`."""
    env._last_rand_vec = np.array(vector)
    env._freeze_rand_vec = True


def goal_position(env) -> np.ndarray:
    """The goal position of the current episode (what the last 3 observation values show)."""
    return np.array(env._target_pos)
