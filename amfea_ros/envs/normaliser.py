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

The relative input frame (``input_frame relative``, :func:`relative_frame`) is a fixed change of coordinates of the
same observation, folded in the same way: positions of the objects and of the goal as seen from the hand, and the
previous frame as the change since it.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..core.tasks import OBS_DIM

ROLLOUT_GOALS = 10
"""Goals per task of the measuring rollouts."""
MIN_SCALE = 0.05
"""Smallest half-range of an input (metres for positions): an input that varies less is centred, not stretched."""
ACTION_STEP = 0.3
"""Standard deviation of the random walk's step per action dimension (the action box is [-1, 1])."""


FRAME = 18
"""Inputs of one frame. Metaworld's observation (``SawyerXYZEnv._get_obs``, ``OBS_DIM`` inputs) is the current
frame (hand position 0:3, gripper opening 3, first object's position 4:7 and quaternion 7:11, second object's 11:14
and 14:18, zeros where a task has one object), the previous frame (18:36, the same layout) and the goal (36:39)."""
HAND = slice(0, 3)
OBJECTS = (slice(4, 7), slice(11, 14))
GOAL = slice(36, 39)


def relative_frame() -> np.ndarray:
    """The ``39 x 39`` matrix ``T`` of the relative input frame: ``T x`` keeps the hand's position, the gripper's
    opening and the objects' quaternions; gives each object's position and the goal's as offsets from the hand
    (``obj - hand``, ``goal - hand``; a missing second object reads ``-hand``); and replaces the previous frame by
    the change since it (``current - previous``, zero at a reset). Invertible (the inverse adds the hand back), so
    every network on raw observations is one on ``T x`` and back; with genes bounded by the box it also changes which
    first-layer weights can be decoded (``W1 @ T``: up to 5 times the box's bound on a hand input, twice on the other
    current-frame inputs; conversely some world-frame weights are out of reach). The offsets are what a
    goal-reaching controller acts on (Metaworld's own scripted policies steer the hand by ``target - hand``): a
    network that acts on them can act on a goal it has never seen as on its own."""
    t = np.eye(OBS_DIM)
    for block in (*OBJECTS, GOAL):
        t[block, HAND] -= np.eye(3)
    t[FRAME : 2 * FRAME, :FRAME] += np.eye(FRAME)  # previous -> current - previous
    t[FRAME : 2 * FRAME, FRAME : 2 * FRAME] *= -1.0
    return t


def rollout_seeds(run_seed: int, task_name: str) -> list[int]:
    """Goal seeds of the measuring rollouts of ``task_name`` (a stream of their own)."""
    state = np.random.SeedSequence([int(run_seed), zlib.crc32(task_name.encode()), 11]).generate_state(ROLLOUT_GOALS)
    return [int(s) for s in state]


def observed_ranges(task_name: str, steps: int, run_seed: int,
                    frame: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per input of ``task_name``: the lowest and highest value over the measuring rollouts (of ``frame @ obs``
    where a frame is given)."""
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
        if frame is not None:
            seen = seen @ frame.T
        low = seen.min(axis=0) if low is None else np.minimum(low, seen.min(axis=0))
        high = seen.max(axis=0) if high is None else np.maximum(high, seen.max(axis=0))
    env.close()
    return low, high


def rollout_normaliser(task_name: str, steps: int, run_seed: int,
                       frame: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(shift, scale)`` of ``task_name``'s inputs, of ``frame @ obs`` where a frame is given (see the module's
    docstring)."""
    low, high = observed_ranges(task_name, steps, run_seed, frame)
    return (low + high) / 2.0, np.maximum((high - low) / 2.0, MIN_SCALE)
