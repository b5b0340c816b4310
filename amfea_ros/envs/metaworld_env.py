"""Metaworld 3.1.1 scenes for evaluation: MT-style envs (goal visible), fixed or per-episode randomized goals.

This module is the one place outside :mod:`.fast` (which subclasses the task classes) that touches Metaworld's
private attributes: how a task is configured without a benchmark object, how a goal is drawn, frozen and read.

Goals are drawn the way Metaworld draws them (``_get_state_rand_vec`` inside ``reset``, which also rejects
invalid layouts), from the env's own seeded generator, so a (task, seed) pair always gives the same goal.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..settings import GOAL_MODES

__all__ = ["GOAL_MODES", "command_goal", "commandable_goal", "episode_seeds", "freeze_goal", "goal_position",
           "goal_seed", "goal_space", "individual_seeds", "make_env", "mt1_tasks", "seed_goal", "suite_task_env",
           "suite_tasks"]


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


EPISODE_STEPS = 500
"""Metaworld's episode length (its ``max_path_length``), which the held-out protocol runs."""


def make_env(task_name: str, *, max_steps: int = EPISODE_STEPS, fast: bool = True):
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


_BENCHMARKS: dict[tuple[str, int], list] = {}


def cache_dir() -> Path:
    """Where the suites' goal sets are kept between processes: ``$AMFEA_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/amfea_ros``, else ``~/.cache/amfea_ros``."""
    if os.environ.get("AMFEA_CACHE_DIR"):
        return Path(os.environ["AMFEA_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "amfea_ros"


def suite_tasks(suite: str, seed: int) -> list:
    """``metaworld.<suite>(seed=seed).train_tasks``: the suite's 50 goals per task, as Metaworld draws them (a reset
    of each task's env per goal, in the suite's order, from the global generator seeded with ``seed``: MT10 ~5 s,
    MT50 ~30 s). The goal vectors are kept in :func:`cache_dir` (one ``.npz`` of floats per suite, seed and Metaworld
    version, no pickle), and the tasks are encoded from them exactly as Metaworld encodes its own, so a later process
    gets the same tasks without the resets. A cache file that is missing, unreadable or of another shape is drawn
    again and rewritten."""
    import metaworld
    from metaworld import env_dict

    classes, arguments = getattr(env_dict, f"{suite}_V3"), getattr(env_dict, f"{suite}_V3_ARGS_KWARGS")
    return _benchmark_tasks(suite, seed, classes, arguments, lambda: getattr(metaworld, suite)(seed=int(seed)))


def mt1_tasks(task_name: str, seed: int) -> list:
    """``metaworld.MT1(task_name, seed=seed).train_tasks`` (the 50 goals of ``custom-mt-envs``' env of the task,
    ~0.5 s of resets), kept and rebuilt as :func:`suite_tasks` keeps a suite's."""
    import metaworld
    from metaworld import env_dict

    if task_name not in env_dict.ALL_V3_ENVIRONMENTS:
        raise ValueError(f"unknown Metaworld task {task_name!r}")
    classes = {task_name: env_dict.ALL_V3_ENVIRONMENTS[task_name]}
    arguments = {task_name: env_dict.ML1_ARGS_KWARGS[task_name]}
    return _benchmark_tasks(f"MT1-{task_name}", seed, classes, arguments,
                            lambda: metaworld.MT1(task_name, seed=int(seed)))


def _benchmark_tasks(benchmark: str, seed: int, classes: dict, arguments: dict, draw) -> list:
    """The train tasks of a Metaworld benchmark object (``draw()`` builds it), from the process's memo, else from
    the goal vectors kept in :func:`cache_dir`, else drawn by Metaworld and kept."""
    import metaworld

    key = (benchmark, int(seed))
    if key in _BENCHMARKS:
        return _BENCHMARKS[key]
    path = cache_dir() / f"{benchmark}-seed{int(seed)}-metaworld{_metaworld_version()}.npz"
    vectors = _read_goal_vectors(path, list(classes))
    if vectors is None:
        bench = draw()
        vectors = {name: np.array([pickle.loads(t.data)["rand_vec"] for t in bench.train_tasks
                                   if t.env_name == name]) for name in classes}
        _write_goal_vectors(path, vectors)
    tasks = []
    for name, cls in classes.items():
        kwargs = {k: v for k, v in arguments[name]["kwargs"].items() if k != "task_id"}
        tasks += [metaworld._encode_task(name, {**kwargs, "rand_vec": vector, "env_cls": cls, **metaworld._MT_OVERRIDE})
                  for vector in vectors[name]]
    _BENCHMARKS[key] = tasks
    return tasks


def _metaworld_version() -> str:
    from importlib.metadata import version

    return version("metaworld")


def _read_goal_vectors(path: Path, names: list[str]) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as f:
            vectors = {name: np.array(f[name], dtype=np.float64) for name in names}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    if any(v.ndim != 2 or len(v) != metaworld_goals() or not np.isfinite(v).all() for v in vectors.values()):
        return None
    return vectors


def _write_goal_vectors(path: Path, vectors: dict[str, np.ndarray]) -> None:
    """Written whole or not at all (a temporary file renamed); a cache that cannot be written is only slower."""
    temporary = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".npz", delete=False) as f:
            temporary = f.name
            np.savez(f, **vectors)
        os.replace(temporary, path)
    except OSError:
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)


def metaworld_goals() -> int:
    """Goals per task of Metaworld's benchmarks (50)."""
    import metaworld

    return int(metaworld._N_GOALS)


def suite_task_env(suite: str, task_name: str, seed: int, *, fast: bool = False, render: dict | None = None):
    """Env ``task_name`` of Metaworld's own ``gym.make_vec("Meta-World/<suite>", seed=seed)`` vector env, built
    alone: the same class, the same 50 pre-generated goals (:func:`suite_tasks`), seed and wrappers (500-step time
    limit, terminate on success, episode statistics, random goal per reset) as the suite's vector env gives it.
    Metaworld builds these only as a whole vector (``metaworld._init_each_env`` per env); building one lets each task
    run in its own process. ``fast``: the task class with fast stepping (:mod:`.fast`, bit-identical results), the
    rest as the suite builds it. ``render``: Metaworld's rendering arguments (``render_mode``, ``camera_name``,
    ``width``, ``height``; rendering does not change the episodes)."""
    import metaworld
    from metaworld import env_dict

    classes = getattr(env_dict, f"{suite}_V3")
    names = list(classes)
    tasks = [t for t in suite_tasks(suite, seed) if t.env_name == task_name]
    return metaworld._init_each_env(env_cls=_task_class(classes[task_name], fast), tasks=tasks,
                                    seed=int(seed), env_id=names.index(task_name), num_tasks=len(names),
                                    **(render or {}))


def custom_task_env(task_name: str, seed: int, *, fast: bool = False, render: dict | None = None):
    """The env that ``gym.make_vec("Meta-World/custom-mt-envs", envs_list=[task_name], seed=seed)`` holds, built as
    Metaworld's ``make_mt_envs`` builds it (``MT1(task_name, seed)``'s 50 goals, its wrappers); ``fast`` as in
    :func:`suite_task_env`."""
    import metaworld
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    tasks = mt1_tasks(task_name, seed)
    return metaworld._init_each_env(env_cls=_task_class(ALL_V3_ENVIRONMENTS[task_name], fast), tasks=list(tasks),
                                    seed=int(seed), num_tasks=1, env_id=0, **(render or {}))


def _task_class(stock: type, fast: bool) -> type:
    if not fast:
        return stock
    from .fast import fast_class

    return fast_class(stock)
