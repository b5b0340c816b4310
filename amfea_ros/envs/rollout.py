"""Fitness of a policy on a Metaworld task (Section IV-D): median over E episodes of the return over S steps.

An episode counts as successful when ``info['success']`` is true at any step (Metaworld's own evaluation). With
``early_success_bonus`` > 0, an episode ends at its first success and earns that bonus for every step it did not run
(10 is the largest per-step reward of Metaworld v3), so finishing early never scores below staying on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields

import mujoco
import numpy as np

from ..fitness import ProgressScore
from ..policy import Policy, make_policy
from ..settings import (
    BONUS_FORMS,
    FITNESSES,
    GOAL_MODES,
    EvaluationSettings,
    EvaluatorSettings,
    RunSettings,
    SpaceSettings,
)
from .faults import FaultPlan
from .metaworld_env import freeze_goal, goal_seed, individual_seeds, make_env, seed_goal

FAULT_FITNESS = -1.0
"""Fitness given to an individual whose episode failed (an exception inside the env, a NaN/Inf observation or
reward, or MuJoCo reporting an unstable simulation): below any real return, since Metaworld rewards are >= 0. The
result carries the reason in ``error``; the env is rebuilt for the next individual."""

_UNSTABLE = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")
"""MuJoCo warnings that mean the simulation blew up (MuJoCo then resets the state and carries on silently)."""


@dataclass(frozen=True)
class EvalSettings:
    """How an individual is evaluated, the same for every individual of a run: what an evaluator needs of the
    settings tree (its defaults are the tree's)."""

    episodes: int = EvaluationSettings.episodes
    """E. With fixed goals a Metaworld episode is deterministic, so E > 1 repeats the same return."""
    steps: int = EvaluationSettings.steps
    """S, steps per episode."""
    goals: str = EvaluationSettings.goals
    """``fixed``: one goal per task for the whole run (MT-10); ``random``: new goals every generation, the same for
    all its individuals; ``per_episode``: a fresh goal for every episode of every individual (both MT-10-R)."""
    seed: int = RunSettings.seed
    """Run seed; fixed goals derive from it and the task name."""
    activation: str = SpaceSettings.activation
    early_success_bonus: float = EvaluationSettings.early_success_bonus
    """0: plain return over S steps (the paper). > 0: end on success, add it per step not run."""
    early_success_bonus_form: str = EvaluationSettings.early_success_bonus_form
    """``per_step``: the bonus per step not run; ``authors``: bonus x the env's ``target_reward`` x (S - t)."""
    fitness: str = EvaluationSettings.fitness
    """``return``: an episode is worth its return (the paper); ``progress``: its :class:`ProgressScore`."""

    @classmethod
    def of(cls, settings) -> EvalSettings:
        """From a :class:`amfea_ros.settings.Settings` tree."""
        ev = settings.evaluation
        return cls(episodes=ev.episodes, steps=ev.steps, goals=ev.goals, seed=settings.run.seed,
                   activation=settings.space.activation, early_success_bonus=ev.early_success_bonus,
                   early_success_bonus_form=ev.early_success_bonus_form, fitness=ev.fitness)

    def to_message(self, msg) -> None:
        """Into a lease message (a GenotypeBatch: its fields of these names), the one way onto the wire."""
        for f in fields(self):
            setattr(msg, f.name, getattr(self, f.name))

    @classmethod
    def from_message(cls, msg) -> EvalSettings:
        """From a (validated) lease message: the one way back."""
        return cls(**{f.name: getattr(msg, f.name) for f in fields(cls)})

    def __post_init__(self) -> None:
        if self.goals not in GOAL_MODES:
            raise ValueError(f"goals must be one of {GOAL_MODES}, got {self.goals!r}")
        if self.episodes < 1 or self.steps < 1:
            raise ValueError(f"episodes and steps must be >= 1, got {self.episodes}, {self.steps}")
        if not (math.isfinite(self.early_success_bonus) and self.early_success_bonus >= 0):
            raise ValueError(f"early_success_bonus must be finite and >= 0, got {self.early_success_bonus}")
        if self.early_success_bonus_form not in BONUS_FORMS:
            raise ValueError(f"early_success_bonus_form must be one of {BONUS_FORMS}, got "
                             f"{self.early_success_bonus_form!r}")
        if self.fitness not in FITNESSES:
            raise ValueError(f"fitness must be one of {FITNESSES}, got {self.fitness!r}")
        if self.fitness == "progress" and self.early_success_bonus > 0:
            raise ValueError("early_success_bonus applies to the return fitness; the progress fitness ends an "
                             "episode at its first success and pays for its earliness itself")


@dataclass
class EvalResult:
    fitness: float
    success: float
    """Fraction of the E episodes that succeeded at some step."""
    steps: int
    returns: list[float] = field(default_factory=list)
    seconds: float = 0.0
    error: str = ""
    successes: list[bool] = field(default_factory=list)
    """Whether each episode succeeded (with ``returns``: what :func:`assemble` needs of a chunk of episodes)."""
    transitions: dict[str, np.ndarray] | None = None
    """Where the job asked for them (``record``), every step of its episodes as float32 arrays
    (:data:`TRANSITION_KEYS`), in episode order (what a learner trains on, :mod:`amfea_ros.learn`); None otherwise."""


TRANSITION_KEYS = ("obs", "action", "reward", "fitness", "next_obs")
"""The arrays of :attr:`EvalResult.transitions`: the observation, the action, the env's reward, the step's share of
the episode's fitness (the shares of an episode sum to its fitness: the reward, plus an early-success bonus at the
success; with the progress fitness the score's increase at the step) and the next observation."""

SCALARS = frozenset({"reward", "fitness"})
"""The keys of one value a step."""


class Trace:
    """The transitions of one evaluation, step by step (:func:`run_episode`'s ``trace``)."""

    __slots__ = ("rows",)

    def __init__(self) -> None:
        self.rows: list[list] = []

    def add(self, obs, action, reward: float, next_obs) -> None:
        """One step, its fitness share the reward (:meth:`pay` changes it)."""
        self.rows.append([np.array(obs, dtype=np.float32), np.array(action, dtype=np.float32), reward, reward,
                          np.array(next_obs, dtype=np.float32)])

    def pay(self, share: float) -> None:
        """The last step's share of the fitness."""
        self.rows[-1][3] = share

    def arrays(self) -> dict[str, np.ndarray]:
        columns = list(zip(*self.rows)) if self.rows else [()] * len(TRANSITION_KEYS)
        return {key: (np.asarray(col, dtype=np.float32) if key in SCALARS else
                      np.asarray(col, dtype=np.float32).reshape(len(self.rows), -1))
                for key, col in zip(TRANSITION_KEYS, columns)}


def assemble(chunks: list[EvalResult]) -> EvalResult:
    """One individual's result from the results of its episode chunks, in episode order (whoever ran them): the
    median return and the success rate over all their episodes, exactly what one evaluation of every episode gives;
    a chunk's fault is the individual's (its env steps then count the other chunks' episodes, which one evaluation,
    ending at the fault, would not have run)."""
    returns = [r for c in chunks for r in c.returns]
    successes = [ok for c in chunks for ok in c.successes]
    steps, seconds = sum(c.steps for c in chunks), sum(c.seconds for c in chunks)
    fault = next((c for c in chunks if c.error), None)
    if fault is not None:
        return EvalResult(FAULT_FITNESS, 0.0, steps, returns, seconds, fault.error, successes)
    traced = [c.transitions for c in chunks if c.transitions is not None]
    transitions = ({key: np.concatenate([t[key] for t in traced]) for key in TRANSITION_KEYS}
                   if traced and len(traced) == len(chunks) else None)
    return EvalResult(float(np.median(returns)), float(np.mean(successes)), steps, returns, seconds, "", successes,
                      transitions)


class TaskEvaluator:
    """Evaluates policies; builds one env per task lazily and keeps it (one process, one cache).

    ``fast`` (the default) steps the envs through :mod:`.fast`, which gives the same observations, rewards and
    success as stock Metaworld; ``fast=False`` uses the stock classes.
    """

    def __init__(self, settings: EvalSettings, *, fast: bool = EvaluatorSettings.fast_env) -> None:
        self.settings = settings
        self.fast = bool(fast)
        self._envs: dict[str, object] = {}
        self._goals: dict[tuple[str, int], np.ndarray] = {}
        self._faults = FaultPlan()

    @property
    def cached_envs(self) -> int:
        return len(self._envs)

    def env(self, task_name: str):
        env = self._envs.get(task_name)
        if env is None:
            env = make_env(task_name, max_steps=self.settings.steps, fast=self.fast)
            if self.settings.goals == "fixed":
                seed_goal(env, goal_seed(self.settings.seed, task_name), freeze=True)
            self._envs[task_name] = env
        return env

    def evaluate(
        self,
        task_name: str,
        architecture: tuple[int, ...],
        params: np.ndarray,
        episode_seeds: list[int] | None = None,
        tick=None,
        individual: int | None = None,
        episodes: range | None = None,
        record: bool = False,
    ) -> EvalResult:
        """Run E episodes of the decoded network on ``task_name``. Faults give FAULT_FITNESS, never an exception.
        ``tick()`` is called after every episode (an evaluator node keeps its heartbeat going). With randomized
        goals ``episode_seeds`` are the generation's; ``per_episode`` goals also need the ``individual``'s id.
        ``episodes``: only these of the E (a chunk; :func:`assemble` makes the individual's result of its chunks,
        the same as one call for all: each episode starts from its own reset and goal). ``record``: the result
        carries the episodes' transitions (none of a faulty evaluation)."""
        start = time.perf_counter()
        s = self.settings
        try:
            policy = make_policy(architecture, params, s.activation)
        except ValueError as exc:
            return EvalResult(FAULT_FITNESS, 0.0, 0, [], time.perf_counter() - start, f"bad parameters: {exc}")
        returns, successes, steps = [], [], 0
        trace = Trace() if record else None
        try:
            seeds = self._goal_seeds(episode_seeds, individual)
            real = self.env(task_name)
            env = self._faults.wrap(real)
            for e in range(s.episodes) if episodes is None else episodes:
                if seeds is not None:
                    self._set_goal(real, task_name, seeds[e])  # on the env itself, not a wrapper
                ret, ok, n = run_episode(env, policy, s.steps, s.early_success_bonus, s.early_success_bonus_form,
                                         s.fitness, trace)
                returns.append(ret)
                successes.append(ok)
                steps += n
                if tick is not None:
                    tick()
        except Exception as exc:  # an env fault must not take the evaluator down
            self._envs.pop(task_name, None)
            return EvalResult(FAULT_FITNESS, 0.0, steps, returns, time.perf_counter() - start,
                              f"{type(exc).__name__}: {exc}", successes)
        return EvalResult(float(np.median(returns)), float(np.mean(successes)), steps, returns,
                          time.perf_counter() - start, "", successes, None if trace is None else trace.arrays())

    def _goal_seeds(self, episode_seeds: list[int] | None, individual: int | None) -> list[int] | None:
        """The goal seed of each episode (None: the task's fixed goal)."""
        s = self.settings
        if s.goals == "fixed":
            return None
        if episode_seeds is None or len(episode_seeds) != s.episodes:
            raise ValueError(f"randomized goals need {s.episodes} episode seeds, got {episode_seeds}")
        seeds = [int(seed) for seed in episode_seeds]
        if s.goals == "random":
            return seeds
        if individual is None:
            raise ValueError("per_episode goals need the individual's id")
        return individual_seeds(seeds, individual)

    def _set_goal(self, env, task_name: str, seed: int) -> None:
        """Randomized goals: the goal drawn from ``seed`` (one real reset per seed; later episodes reuse the vector,
        and the fast env its reset). The goal vectors of the last few generations are kept."""
        vector = self._goals.get((task_name, seed))
        if vector is None:
            vector = seed_goal(env, seed, freeze=True)
            if len(self._goals) >= 256:
                self._goals.pop(next(iter(self._goals)))
            self._goals[(task_name, seed)] = vector
        else:
            freeze_goal(env, vector)


class EpisodeFault(RuntimeError):
    """The simulation produced a non-finite observation or reward, or MuJoCo found it unstable."""


def _instability(env) -> int:
    data = getattr(env, "data", None)
    if data is None:
        return 0
    return sum(int(data.warning[int(getattr(mujoco.mjtWarning, w))].number) for w in _UNSTABLE)


def run_episode(
    env, policy: Policy, steps: int, early_success_bonus: float = 0.0, bonus_form: str = "per_step",
    fitness: str = "return", trace: Trace | None = None,
) -> tuple[float, bool, int]:
    """One episode from a reset: ``(fitness, success at any step, steps run)``, the fitness its return or, with
    ``fitness`` ``progress``, its :class:`amfea_ros.fitness.ProgressScore` (the episode then ends at its first
    success). ``trace``: every step's transition added to it.

    With ``early_success_bonus`` > 0 the episode ends at its first success, at step ``t`` (0-based), and earns
    ``early_success_bonus * (steps - t - 1)`` (``per_step``) or, as the authors' ``MujocoEnv.test`` does,
    ``early_success_bonus * target_reward * (steps - t)`` with the env's ``target_reward``, 0 where it has none
    (``authors``; in Metaworld v3 only drawer, window, door and handle tasks define one).

    Raises EpisodeFault for a non-finite observation or reward, or when MuJoCo reported the simulation unstable
    during the episode (it then resets the state itself, so the numbers would look normal but mean nothing).
    """
    if fitness == "progress":
        return _progress_episode(env, policy, steps, trace)
    obs, _ = env.reset()
    unstable = _instability(env)
    total, success, ran = 0.0, False, steps
    for t in range(steps):
        obs, reward, truncated, info = _step(env, policy, obs, t, trace)
        total += float(reward)
        if info["success"]:
            success = True
            if early_success_bonus > 0:
                if bonus_form == "authors":
                    bonus = early_success_bonus * float(getattr(env.unwrapped, "target_reward", 0.0)) * (steps - t)
                else:
                    bonus = early_success_bonus * (steps - t - 1)
                total += bonus
                if trace is not None:
                    trace.pay(float(reward) + bonus)
                ran = t + 1
                break
        if truncated:
            ran = t + 1
            break
    _check_stable(env, unstable)
    return total, success, ran


def _step(env, policy: Policy, obs, t: int, trace: Trace | None):
    """One step of the policy: ``(next_obs, reward, truncated, info)``, checked, and into ``trace``."""
    action = policy(obs)
    next_obs, reward, _, truncated, info = env.step(action)
    if not (math.isfinite(reward) and np.all(np.isfinite(next_obs))):
        raise EpisodeFault(f"non-finite observation or reward at step {t}")
    if trace is not None:
        trace.add(obs, action, reward, next_obs)
    return next_obs, reward, truncated, info


def _progress_episode(env, policy: Policy, steps: int, trace: Trace | None) -> tuple[float, bool, int]:
    """:func:`run_episode` with the progress fitness."""
    obs, _ = env.reset()
    unstable = _instability(env)
    score = ProgressScore(steps)
    paid = 0.0
    for t in range(steps):
        obs, reward, truncated, info = _step(env, policy, obs, t, trace)
        ended = score.add(reward, info)
        if trace is not None:
            trace.pay(score.value - paid)
            paid = score.value
        if ended or truncated:
            break
    _check_stable(env, unstable)
    return score.value, score.success_step is not None, score.ran


def _check_stable(env, warnings_before: int) -> None:
    if _instability(env) != warnings_before:
        raise EpisodeFault("MuJoCo reported an unstable simulation (bad qpos/qvel/qacc) during the episode")
