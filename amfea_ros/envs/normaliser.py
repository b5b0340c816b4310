"""Observation normalisation from rollouts: the range each input of a task takes, measured once at a run's start.

Metaworld declares infinite bounds for its object dimensions (and, in the MT setting, a zero-width box for the goal),
so the ranges are measured instead: ``ROLLOUT_GOALS`` goals of the task, drawn the way training goals are drawn
(the env's own seeded generator, from seeds of a stream no training or held-out goal uses), each run for ``steps``
steps under a random walk of actions (each step adds Gaussian noise to the last action, clipped to the action box),
which moves the hand across the workspace and now and then pushes an object. A task's input ``x`` is then read as
``(x - shift) / scale`` with ``shift`` the middle of its observed range and ``scale`` half its width, at least
``MIN_SCALE``: so inputs that hardly move (a quaternion, the goal of a task whose goal barely varies, padding zeros)
are centred without being blown up, and a gap between the rollouts' ranges and what a policy later visits stays
moderate. The normalisation is folded into the first layer of every decoded network
(:class:`amfea_ros.core.space.UnifiedSpace`), so policies read raw observations wherever they run.
"""

from __future__ import annotations

import zlib

import numpy as np

ROLLOUT_GOALS = 10
"""Goals per task of the measuring rollouts."""
MIN_SCALE = 0.05
"""Smallest half-range of an input (metres for positions): an input that varies less is centred, not stretched."""
ACTION_STEP = 0.3
"""Standard deviation of the random walk's step per action dimension (the action box is [-1, 1])."""


def rollout_seeds(run_seed: int, task_name: str) -> list[int]:
    """Goal seeds of the measuring rollouts of ``task_name`` (a stream of their own)."""
    state = np.random.SeedSequence([int(run_seed), zlib.crc32(task_name.encode()), 11]).generate_state(ROLLOUT_GOALS)
    return [int(s) for s in state]


def observed_ranges(task_name: str, steps: int, run_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per input of ``task_name``: the lowest and highest value over the measuring rollouts."""
    from .metaworld_env import make_env, seed_goal

    env = make_env(task_name, max_steps=steps)
    rng = np.random.Generator(np.random.PCG64([int(run_seed), zlib.crc32(task_name.encode()), 13]))
    low = high = None
    for seed in rollout_seeds(run_seed, task_name):
        seed_goal(env, seed, freeze=True)
        obs, _ = env.reset()
        action = np.zeros(env.action_space.shape)
        seen = [obs]
        for _ in range(steps):
            action = np.clip(action + rng.normal(0.0, ACTION_STEP, action.shape), -1.0, 1.0)
            obs, _, _, truncated, _ = env.step(action)
            seen.append(obs)
            if truncated:
                break
        seen = np.asarray(seen, dtype=np.float64)
        low = seen.min(axis=0) if low is None else np.minimum(low, seen.min(axis=0))
        high = seen.max(axis=0) if high is None else np.maximum(high, seen.max(axis=0))
    env.close()
    return low, high


def rollout_normaliser(task_name: str, steps: int, run_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(shift, scale)`` of ``task_name``'s inputs (see the module's docstring)."""
    low, high = observed_ranges(task_name, steps, run_seed)
    return (low + high) / 2.0, np.maximum((high - low) / 2.0, MIN_SCALE)
