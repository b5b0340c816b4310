"""Fault injection for tests and drills: real faults inside real episodes, chosen by an environment variable.

``AMFEA_INJECT_FAULTS=exception@3,nan_obs@5,unstable@7`` makes the 3rd, 5th and 7th evaluation of each evaluator
process fail in that way at the episode's 10th step: an exception raised by ``env.step``, a NaN in the observation,
or a real MuJoCo blow-up (velocities set to 1e20: MuJoCo warns and resets the state).
"""

from __future__ import annotations

import os

import numpy as np

INJECT_ENV = "AMFEA_INJECT_FAULTS"
KINDS = ("exception", "nan_obs", "unstable")


def parse_faults(spec: str) -> dict[int, str]:
    """``"exception@3,nan_obs@5"`` -> ``{3: "exception", 5: "nan_obs"}``."""
    out = {}
    for item in filter(None, (part.strip() for part in spec.split(","))):
        kind, _, at = item.partition("@")
        if kind not in KINDS or not at.isdigit():
            raise ValueError(f"{INJECT_ENV}: bad item {item!r}; expected exception|nan_obs|unstable@N")
        out[int(at)] = kind
    return out


class FaultPlan:
    """Which evaluation of this process fails, and how (empty unless ``AMFEA_INJECT_FAULTS`` is set)."""

    def __init__(self, spec: str | None = None) -> None:
        self.faults = parse_faults(os.environ.get(INJECT_ENV, "") if spec is None else spec)
        self.evaluations = 0

    def wrap(self, env):
        """The env for the next evaluation: ``env`` itself, or a :class:`FaultyEnv` when this one is to fail."""
        self.evaluations += 1
        kind = self.faults.get(self.evaluations)
        return env if kind is None else FaultyEnv(env, kind)


class FaultyEnv:
    """Wraps a real env for one evaluation and makes its 10th step fail the requested way."""

    def __init__(self, env, kind: str) -> None:
        self._env, self._kind, self._t = env, kind, 0

    def __getattr__(self, name):  # reset, data, ... are the real env's
        return getattr(self._env, name)

    def step(self, action):
        self._t += 1
        if self._t == 10:
            if self._kind == "exception":
                raise RuntimeError("injected fault: exception inside env.step")
            if self._kind == "unstable":
                self._env.data.qvel[:] = 1e20
        obs, reward, terminated, truncated, info = self._env.step(action)
        if self._t == 10 and self._kind == "nan_obs":
            obs = obs.copy()
            obs[5] = np.nan
        return obs, reward, terminated, truncated, info
