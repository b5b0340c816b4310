"""The gated waypoint controller (``activation phase``; beyond the paper, docs/algorithm.md "Phase-structured
policies"): a policy of a few phases, each steering the hand to a waypoint with a gripper command, the phase chosen
from the observation alone.

Metaworld's scripted policies have this shape: they read the hand, the gripper's opening, the object and the goal
from the observation, and decide from distances which move comes next (above the object, down to it, grasp, carry
to the goal). This class keeps the shape and leaves every number to the search. Phase ``p`` of ``PHASES`` has

- a gate, ``a_p . f + c_p`` over the features ``f`` below: the phase of the largest gate acts (no memory, so a
  batch of observations, a served stream and a restarted episode all read the same);
- a waypoint ``o + w_p (g - o) + OFFSET d_p``: the object ``o``, moved toward the goal ``g`` by ``w_p`` in [0, 1],
  plus an offset ``d_p`` of up to ``OFFSET`` metres an axis;
- a gain ``k_p`` in [``GAIN_MIN``, ``GAIN_MAX``] and a gripper command ``q_p`` in [-1, 1].

The action is ``clip(k_p (waypoint - hand), -1, 1)`` for the hand and ``q_p`` for the gripper. The features, in
decimetres where they are distances, are the hand's horizontal distance to the object, its height above it, the
object's distance to the goal, the hand's distance to the goal, and the gripper's opening (Metaworld's input 3).
Nothing in it names a task: the object is Metaworld's first object (inputs 4:7), the goal its goal (36:39), the hand
its hand (0:3), the same inputs in every MT10 and MT50 task.

The parameters are those of a linear policy, ``(39, 4)``: ``W`` is ``PHASES`` rows of 39 and ``b`` their 4 gate
biases. Row ``p`` holds ``a_p`` (columns 0:5), ``w_p`` (5), ``d_p`` (6:9), ``k_p`` (9) and ``q_p`` (10), each read
in [-1, 1] (clipped there) and mapped to its range; columns 11:39 are not read. So a phase-structured task is
one of the unified space's layers like any other, bred, transferred between tasks (a phase's waypoint read in every
task the same way) and carried in policy files and messages unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..core.tasks import ACT_DIM, OBS_DIM, parse_hidden
from .mlp import param_count

PHASES = ACT_DIM
"""Phases of the controller: the rows of its ``(39, 4)`` layer (as many as a policy's actions, so that the layer has
the shape of every Metaworld policy's: the architecture checks, files and messages take it as it is)."""
ARCHITECTURE = (OBS_DIM, PHASES)
"""The one architecture a phase-structured policy has (a linear policy's: no hidden layer)."""
OFFSET = 0.2
"""Largest offset of a waypoint from its blend of object and goal, metres an axis."""
GAIN_MIN, GAIN_MAX = 1.0, 26.0
"""The range of a phase's gain (action units a metre; Metaworld's scripted policies use 10-25)."""
FEATURES = 5
"""Inputs of a gate (the module's docstring)."""
USED = FEATURES + 6
"""Columns of a row read: the gate's weights, the blend, the offset, the gain, the gripper command."""

HAND, GRIP, OBJECT, GOAL = slice(0, 3), 3, slice(4, 7), slice(36, 39)


def shape_problem(architecture: Sequence[int]) -> str | None:
    """What is wrong with ``architecture`` for a phase-structured policy (None: nothing)."""
    if tuple(int(a) for a in architecture) != ARCHITECTURE:
        return (f"a phase-structured policy has architecture {list(ARCHITECTURE)} (hidden_layers none), "
                f"got {list(architecture)}")
    return None


class PhasePolicy:
    """A decoded gated waypoint controller. ``params`` is the flat vector of a ``(39, 4)`` layer, ``W`` (row-major,
    4 x 39) then ``b``; ``dtype`` the arithmetic precision (float32, the fast rollout path, by default)."""

    activation = "phase"

    def __init__(self, architecture: Sequence[int], params: np.ndarray, dtype: type = np.float32) -> None:
        if (problem := shape_problem(architecture)) is not None:
            raise ValueError(problem)
        self.architecture = ARCHITECTURE
        self.dtype = np.dtype(dtype)
        flat = np.ascontiguousarray(params, dtype=np.float64)
        rows, cols = PHASES, OBS_DIM
        if flat.shape != (param_count(ARCHITECTURE),):
            raise ValueError(f"architecture {list(ARCHITECTURE)} needs {param_count(ARCHITECTURE)} parameters, "
                             f"got shape {flat.shape}")
        if not np.all(np.isfinite(flat)):
            raise ValueError("policy parameters contain NaN or Inf")
        w = np.clip(flat[: rows * cols].reshape(rows, cols), -1.0, 1.0)
        # float64 throughout, the action cast to ``dtype`` at the end; one observation goes through Python floats
        # (a step's policy in microseconds rather than numpy's per-call overhead), a batch through numpy in the same
        # order of operations, so that a row of a batch is that observation's action to the bit
        self.gate_weights = np.ascontiguousarray(w[:, :FEATURES].T)  # (features, phases)
        self.gate_bias = np.clip(flat[rows * cols :], -1.0, 1.0)
        self.blend = (w[:, 5] + 1.0) / 2.0
        self.offset = OFFSET * w[:, 6:9]
        self.gain = GAIN_MIN + (GAIN_MAX - GAIN_MIN) * (w[:, 9] + 1.0) / 2.0
        self.grip = w[:, 10].copy()
        self._phases = [(self.gate_weights[:, p].tolist(), float(self.gate_bias[p]), float(self.blend[p]),
                         self.offset[p].tolist(), float(self.gain[p]), float(self.grip[p])) for p in range(PHASES)]

    @property
    def obs_dim(self) -> int:
        return OBS_DIM

    @property
    def act_dim(self) -> int:
        return ACT_DIM

    def features(self, obs: np.ndarray) -> np.ndarray:
        """The gates' inputs of a batch of observations ``(n, 39)``: ``(n, FEATURES)``, float64."""
        x = np.asarray(obs, dtype=np.float64)
        h, o, g = x[:, HAND].T, x[:, OBJECT].T, x[:, GOAL].T
        dx, dy = o[0] - h[0], o[1] - h[1]
        og, hg = g - o, g - h
        return np.stack([
            10.0 * np.sqrt(dx * dx + dy * dy),
            10.0 * (h[2] - o[2]),
            10.0 * np.sqrt(og[0] * og[0] + og[1] * og[1] + og[2] * og[2]),
            10.0 * np.sqrt(hg[0] * hg[0] + hg[1] * hg[1] + hg[2] * hg[2]),
            x[:, GRIP],
        ], axis=1)

    def gates(self, obs: np.ndarray) -> np.ndarray:
        """Every phase's gate of a batch ``(n, 39)``: ``(n, PHASES)``, summed feature by feature in order."""
        f = self.features(obs)
        total = f[:, 0:1] * self.gate_weights[0]
        for i in range(1, FEATURES):
            total = total + f[:, i : i + 1] * self.gate_weights[i]
        return total + self.gate_bias

    def phase(self, obs: np.ndarray) -> np.ndarray:
        """The acting phase of each observation of a batch ``(n, 39)`` (the first of equal gates)."""
        return np.argmax(self.gates(obs), axis=1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions for one observation ``(39,)`` or a batch ``(n, 39)``, in the policy's dtype."""
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim not in (1, 2) or x.shape[-1] != OBS_DIM:
            raise ValueError(f"a phase-structured policy reads observations of {OBS_DIM} inputs (one, or a batch of "
                             f"rows), got shape {x.shape}")
        if x.ndim == 1:
            return np.array(self._one(x.tolist()), dtype=self.dtype)
        p = self.phase(x)
        hand, obj, goal = x[:, HAND], x[:, OBJECT], x[:, GOAL]
        waypoint = obj + self.blend[p, None] * (goal - obj) + self.offset[p]
        action = np.empty((x.shape[0], ACT_DIM), dtype=self.dtype)
        action[:, :3] = np.clip(self.gain[p, None] * (waypoint - hand), -1.0, 1.0)
        action[:, 3] = self.grip[p]
        return action

    def _one(self, v: list[float]) -> list[float]:
        """One observation's action, in Python floats (the batch path's operations, in its order)."""
        h, q, o, g = v[0:3], v[3], v[4:7], v[36:39]
        dx, dy = o[0] - h[0], o[1] - h[1]
        og = [g[i] - o[i] for i in range(3)]
        hg = [g[i] - h[i] for i in range(3)]
        f = (10.0 * math.sqrt(dx * dx + dy * dy), 10.0 * (h[2] - o[2]),
             10.0 * math.sqrt(og[0] * og[0] + og[1] * og[1] + og[2] * og[2]),
             10.0 * math.sqrt(hg[0] * hg[0] + hg[1] * hg[1] + hg[2] * hg[2]), q)
        best, best_gate = None, -math.inf
        for phase in self._phases:
            a = phase[0]
            gate = f[0] * a[0]
            for i in range(1, FEATURES):
                gate = gate + f[i] * a[i]
            gate = gate + phase[1]
            if best is None or gate > best_gate:
                best, best_gate = phase, gate
        _, _, blend, offset, gain, grip = best
        return [min(1.0, max(-1.0, gain * ((o[i] + blend * og[i] + offset[i]) - h[i]))) for i in range(3)] + [grip]


def settings_problem(activation: str, hidden_layers: str, obs_norm: str, input_frame: str) -> str | None:
    """Why a run's space settings cannot decode phase-structured policies (None: they can, or the policy is a
    network). The controller reads raw observations and its own columns, so nothing may be folded into them."""
    if activation != PhasePolicy.activation:
        return None
    checks = (("hidden_layers", hidden_layers, parse_hidden(hidden_layers) == ()),
              ("obs_norm", obs_norm, obs_norm == "none"), ("input_frame", input_frame, input_frame == "world"))
    wrong = [f"{name} {value!r}" for name, value, ok in checks if not ok]
    if wrong:
        return (f"activation phase needs hidden_layers none, obs_norm none and input_frame world (its parameters "
                f"are read as they are, nothing folded into them); got {', '.join(wrong)}")
    return None
