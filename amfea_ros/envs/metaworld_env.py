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

__all__ = ["GOAL_MODES", "command_goal", "commandable_goal", "episode_seeds", "freeze_goal", "goal_position",
           "goal_seed", "goal_space", "individual_seeds", "make_env", "seed_goal", "suite_task_env"]


def goal_seed(run_seed: int, task_name: str) -> int:
    """The seed of ``task_name``'s fixed goal. It depends on the name, not the position: twin tasks share a goal."""
    return int(np.random.SeedSequence([int(run_seed), zlib.crc32(task_name.encode())]).generate_state(1)[0])


def episode_seeds(run_seed: int, generation: int, episodes: int) -> list[int]:
    """Goal seeds of a generation's E episodes in randomized-goal mode (common to all individuals of it)."""
    state = np.random.SeedSequence([int(run_seed), int(generation), 7]).generate_state(episodes)
    return [int(s) for s in state]


def individual_seeds(seeds: list[int], individual: int) -> list[int]:
    """``per_episode`` goals: the goal seeds of one individual's episodes, from its generation's :func:`episode_seeds`
    and its id, so that no two evaluations of a generation share a goal (a survivor evaluated again gets new ones)."""
    return [int(np.random.SeedSequence([int(s), int(individual), 11]).generate_state(1)[0]) for s in seeds]


def make_env(task_name: str, *, max_steps: int = 500, fast: bool = True):
    """A raw Metaworld v3 env of ``task_name`` configured as in the MT benchmarks (goal in the observation).

    ``fast`` gives the same task class with its hot Python replaced (:mod:`.fast`, bit-identical results);
    ``fast=False`` the stock class.
    """
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS, ML1_ARGS_KWARGS

    if task_name not in ALL_V3_ENVIRONMENTS:
        raise ValueError(f"unknown Metaworld task {task_name!r}")
    env = _task_class(ALL_V3_ENVIRONMENTS[task_name], fast)()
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


def commandable_goal(env) -> bool:
    """Whether the task's goal position can be set on its own: its random vector ends with the goal (reach, push,
    pick-place, ...), rather than the goal following from an object (door, drawer, button, ...)."""
    space, goal = env._random_reset_space, env.goal_space
    return bool(np.allclose(space.low[-3:], goal.low) and np.allclose(space.high[-3:], goal.high)
                and np.all(goal.high > goal.low))


def goal_space(env) -> tuple[np.ndarray, np.ndarray]:
    """The box (low, high) of the task's goal positions, in metres in the world frame."""
    return np.array(env.goal_space.low), np.array(env.goal_space.high)


def command_goal(env, position: np.ndarray) -> None:
    """Every later reset builds the current scene with its goal at ``position`` (see :func:`commandable_goal`)."""
    vector = np.array(env._last_rand_vec, dtype=float)
    vector[-3:] = position
    freeze_goal(env, vector)


def goal_position(env) -> np.ndarray:
    """The goal position of the current episode (what the last 3 observation values show)."""
    return np.array(env._target_pos)


_BENCHMARKS: dict[tuple[str, int], object] = {}


def suite_task_env(suite: str, task_name: str, seed: int, *, fast: bool = False, render: dict | None = None):
    """Env ``task_name`` of Metaworld's own ``gym.make_vec("Meta-World/<suite>", seed=seed)`` vector env, built
    alone: the same class, the same 50 pre-generated goals, seed and wrappers (500-step time limit, terminate on
    success, episode statistics, random goal per reset) as the suite's vector env gives it. Metaworld builds these
    only as a whole vector (``metaworld._init_each_env`` per env); building one lets each task run in its own
    process. The suite's goal sets are built once per process and seed (MT10 ~5 s, MT50 ~30 s). ``fast``: the task
    class with fast stepping (:mod:`.fast`, bit-identical results), the rest as the suite builds it. ``render``:
    Metaworld's rendering arguments (``render_mode``, ``camera_name``, ``width``, ``height``; rendering does not change
    the episodes)."""
    import metaworld

    key = (suite, int(seed))
    if key not in _BENCHMARKS:
        _BENCHMARKS[key] = getattr(metaworld, suite)(seed=int(seed))
    bench = _BENCHMARKS[key]
    names = list(bench.train_classes)
    tasks = [t for t in bench.train_tasks if t.env_name == task_name]
    return metaworld._init_each_env(env_cls=_task_class(bench.train_classes[task_name], fast), tasks=tasks,
                                    seed=int(seed), env_id=names.index(task_name), num_tasks=len(names),
                                    **(render or {}))


def custom_task_env(task_name: str, seed: int, *, fast: bool = False, render: dict | None = None):
    """The env that ``gym.make_vec("Meta-World/custom-mt-envs", envs_list=[task_name], seed=seed)`` holds, built as
    Metaworld's ``make_mt_envs`` builds it (``MT1(task_name, seed)``'s 50 goals, its wrappers); ``fast`` as in
    :func:`suite_task_env`."""
    import metaworld

    bench = metaworld.MT1(task_name, seed=int(seed))
    return metaworld._init_each_env(env_cls=_task_class(bench.train_classes[task_name], fast),
                                    tasks=list(bench.train_tasks), seed=int(seed), num_tasks=1, env_id=0,
                                    **(render or {}))


def _task_class(stock: type, fast: bool) -> type:
    if not fast:
        return stock
    from .fast import fast_class

    return fast_class(stock)
