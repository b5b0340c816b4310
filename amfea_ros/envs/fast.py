"""Fast stepping for Metaworld 3.1.1: the stock task classes with their hot Python replaced.

Profiling ``env.step`` (``python -m benchmarks.profile_step``) shows MuJoCo's ``mj_step`` at 11–28 % of the time;
the rest is Python around it. Each replacement below computes the same floating-point operations in the same order as
the stock code it replaces, so observations, rewards and success are bit-identical (``tests/test_fast_env.py`` checks
all 50 tasks):

- ``touching_object``: the per-contact Python loops over ``data.contact`` become array masks over its columns; the
  contact forces are still summed one by one in contact order.
- ``Rotation.from_matrix(m).as_quat()`` (scipy, ~100 µs a call, 22 of 50 tasks): the same Markley branch and the same
  normalisation in scalar arithmetic. Matrices that are not orthonormal to well within scipy's own tolerance (which it
  would orthogonalise) or have a non-positive determinant (which it rejects) still go to scipy.
- observation assembly: cached body ids and preallocated arrays instead of named lookups, ``np.split`` and ``hstack``;
  ``get_body_com`` by cached body id; the MjData arrays read every step (``xpos``, ``site_xpos``, the mocap pose) as
  views taken once, since each attribute access of the bindings builds a new array object; the mocap update on the
  one mocap body's row.
- ``reset`` with a frozen goal: after one real reset per goal, the full MuJoCo integration state (``mj_getState``), the
  model arrays that ``reset_model`` writes (goal sites, object bodies), the env's plain Python attributes and the reset
  observation are cached and restored. ``mj_forward`` is deliberately not
  called after restoring: stock's state after reset already is the post-``mj_forward`` state, and another forward
  would perturb the solver's warm start.
- construction: a task's scene XML is compiled once per process and each env starts from a copy of that model
  (``mj_copyModel``, about 10x cheaper than compiling it again: evaluators, the normaliser and every held-out
  evaluation build their envs again and again).

Everything else (rewards, success, mocap control, clipping) is the stock code. ``make_env(..., fast=False)`` gives the
stock env; the evaluators use the fast one unless told otherwise (``fast_env: false``).
"""

from __future__ import annotations

import copy
import math
import types
from collections import OrderedDict
from typing import Any

import mujoco
import numpy as np
from metaworld.utils import reward_utils as _reward_utils

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_MODEL_FIELDS = ("body_pos", "body_quat", "site_pos", "site_quat", "geom_pos", "geom_quat", "eq_data")
"""Model arrays that task ``reset_model``s write (goal sites, object bodies, welds): part of a cached reset."""
_RESET_CACHE_SIZE = 16
"""Goals whose reset is kept per env: one in fixed-goal mode; a generation's E goals in randomized mode."""
_COMPILED: dict[str, mujoco.MjModel] = {}
"""Scene XML path -> the model MuJoCo compiled from it, never stepped: each env starts from a copy of it."""


_clip = np._core.umath.clip
"""The ufunc behind ``np.clip`` (which adds two Python wrapper calls around it)."""
_MOCAP_QUAT = np.array([1, 0, 1, 0])


class _Quat:
    __slots__ = ("_q",)

    def __init__(self, q: np.ndarray) -> None:
        self._q = q

    def as_quat(self) -> np.ndarray:
        return self._q.copy()


class FastRotation:
    """Stands in for ``scipy.spatial.transform.Rotation`` inside the task classes: ``from_matrix(m).as_quat()``."""

    @staticmethod
    def from_matrix(matrix: Any):
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (3, 3):
            return _scipy_rotation().from_matrix(matrix)
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = m.ravel().tolist()
        if not _clearly_rotation(m00, m01, m02, m10, m11, m12, m20, m21, m22):
            return _scipy_rotation().from_matrix(matrix)
        rows = ((m00, m01, m02), (m10, m11, m12), (m20, m21, m22))
        trace = m00 + m11 + m22
        decision = (m00, m11, m22, trace)
        choice = 0
        for i in (1, 2, 3):
            if decision[i] > decision[choice]:
                choice = i
        q = [0.0, 0.0, 0.0, 0.0]
        if choice != 3:
            i = choice
            j = (i + 1) % 3
            k = (j + 1) % 3
            q[i] = 1 - trace + 2 * rows[i][i]
            q[j] = rows[j][i] + rows[i][j]
            q[k] = rows[k][i] + rows[i][k]
            q[3] = rows[k][j] - rows[j][k]
        else:
            q[0] = m21 - m12
            q[1] = m02 - m20
            q[2] = m10 - m01
            q[3] = 1 + trace
        norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        return _Quat(np.array([q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]))


def _scipy_rotation():
    from scipy.spatial.transform import Rotation

    return Rotation


def _clearly_rotation(m00, m01, m02, m10, m11, m12, m20, m21, m22) -> bool:
    """True when scipy would surely accept ``m`` as orthonormal (it checks M Mᵀ ≈ I to atol 1e-12 off the diagonal,
    1e-5 + 1e-12 on it) and its determinant is positive. The margins here are 10× inside scipy's, so the rounding of a
    differently ordered Gram product cannot flip the decision; borderline matrices go to scipy."""
    d0 = m00 * m00 + m01 * m01 + m02 * m02 - 1.0
    d1 = m10 * m10 + m11 * m11 + m12 * m12 - 1.0
    d2 = m20 * m20 + m21 * m21 + m22 * m22 - 1.0
    o01 = m00 * m10 + m01 * m11 + m02 * m12
    o02 = m00 * m20 + m01 * m21 + m02 * m22
    o12 = m10 * m20 + m11 * m21 + m12 * m22
    if not (abs(d0) < 1e-6 and abs(d1) < 1e-6 and abs(d2) < 1e-6):
        return False
    if not (abs(o01) < 1e-13 and abs(o02) < 1e-13 and abs(o12) < 1e-13):
        return False
    det = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
    return det > 0.5


def _fast_tolerance(x, bounds=(0.0, 0.0), margin=0.0, sigmoid="gaussian", value_at_margin=0.1):
    """``reward_utils.tolerance`` for a float64 scalar without the 0-d array round trips; arrays and other dtypes go to
    the stock function. The sigmoid is still the stock ``_sigmoids`` on the same float64 distance, so it is the same
    number; inside the bounds the stock code evaluates the sigmoid and discards it, here it is skipped."""
    if type(x) not in _FLOAT64 or type(margin) not in _FLOAT64_OR_INT:
        return _reward_utils.tolerance(x, bounds, margin, sigmoid, value_at_margin)
    lower, upper = bounds
    if type(lower) not in _FLOAT64_OR_INT or type(upper) not in _FLOAT64_OR_INT:
        return _reward_utils.tolerance(x, bounds, margin, sigmoid, value_at_margin)
    if lower > upper:
        raise ValueError("Lower bound must be <= upper bound.")
    if margin < 0:
        raise ValueError(f"`margin` must be non-negative. Current value: {margin}")
    in_bounds = lower <= x and x <= upper
    if margin == 0:
        return 1.0 if in_bounds else 0.0
    if in_bounds:
        return 1.0
    d = np.float64(float(lower - x if x < lower else x - upper)) / margin
    return float(_reward_utils._sigmoids(d, value_at_margin, sigmoid))


_FLOAT64 = (float, np.float64)
_FLOAT64_OR_INT = (float, np.float64, int)


def _fast_norm(x, ord=None, axis=None, keepdims=False):
    """``np.linalg.norm`` of a 1-D float64 array: numpy computes ``sqrt(x.dot(x))``, so does this."""
    if (ord is None and axis is None and not keepdims and type(x) is np.ndarray and x.ndim == 1
            and x.dtype == np.float64):
        return np.float64(math.sqrt(x.dot(x)))
    return np.linalg.norm(x, ord=ord, axis=axis, keepdims=keepdims)


def _namespaces() -> dict[str, Any]:
    """Replacement globals for the task classes' methods: the same modules with the hot functions swapped."""
    from metaworld.utils import reward_utils

    fast_reward_utils = types.ModuleType(reward_utils.__name__)
    fast_reward_utils.__dict__.update(vars(reward_utils))
    fast_reward_utils.tolerance = _fast_tolerance
    fast_linalg = types.ModuleType(np.linalg.__name__)
    fast_linalg.__dict__.update(vars(np.linalg))
    fast_linalg.norm = _fast_norm
    fast_np = types.ModuleType(np.__name__)
    fast_np.__dict__.update(vars(np))
    fast_np.linalg = fast_linalg
    return {"Rotation": FastRotation, "reward_utils": fast_reward_utils, "np": fast_np}


def _rebound(func: types.FunctionType, replacements: dict[str, Any]) -> types.FunctionType | None:
    """``func`` with some global names resolved to replacements (same code, closure and defaults), or None."""
    names = [n for n in replacements if n in func.__code__.co_names and func.__globals__.get(n) is not None]
    if not names:
        return None
    namespace = dict(func.__globals__)
    namespace.update({n: replacements[n] for n in names})
    fast = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__, func.__closure__)
    fast.__kwdefaults__ = func.__kwdefaults__
    fast.__qualname__ = func.__qualname__
    fast.__doc__ = func.__doc__
    return fast


def _is_plain(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str, np.generic))


class FastSawyerMixin:
    """Overrides of ``SawyerXYZEnv`` methods; mixed in before a stock task class (see :func:`fast_class`)."""

    _fast_ready = False
    _stock_name = ""

    @property
    def task_name(self) -> str:
        """The stock class's name, as stock sets it: Metaworld's evaluation maps it back to the task."""
        return self._stock_name

    @task_name.setter
    def task_name(self, value: str) -> None:  # stock's __init__ writes its class's name: ours stays the stock one
        pass

    def _fast_stale(self) -> bool:
        """Whether the cached ids and views are missing or belong to another MjData (an env rebuilt its data,
        as an unpickled one does)."""
        return not self._fast_ready or self.data is not self._fast_data

    def _fast_init(self) -> None:
        model = self.model
        body = mujoco.mjtObj.mjOBJ_BODY
        self._fast_hand = mujoco.mj_name2id(model, body, "hand")
        self._fast_rclaw = mujoco.mj_name2id(model, body, "rightclaw")
        self._fast_lclaw = mujoco.mj_name2id(model, body, "leftclaw")
        self._fast_lpad = self.data.geom("leftpad_geom").id
        self._fast_rpad = self.data.geom("rightpad_geom").id
        self._fast_rfinger = self.data.site("rightEndEffector").id
        self._fast_lfinger = self.data.site("leftEndEffector").id
        self._fast_sites: dict[str, int] = {}
        self._fast_bodies: dict[str, int] = {}
        # views into MjData's buffers, read once: each attribute access of the bindings builds a new array object
        data = self.data
        self._fast_data = data
        self._fast_xpos = data.xpos
        self._fast_site_xpos = data.site_xpos
        self._fast_mocap_pos = data.mocap_pos
        self._fast_mocap_quat = data.mocap_quat
        self._fast_one_mocap = model.nmocap == 1  # Metaworld's Sawyer: the hand's mocap body, alone
        self._fast_state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
        self._fast_resets: OrderedDict[bytes, tuple] = OrderedDict()
        self._fast_ready = True

    # -- construction ---------------------------------------------------------------------------------------
    def _initialize_simulation(self):
        """Stock ``MujocoEnv._initialize_simulation`` with the scene compiled once per process (:data:`_COMPILED`):
        the env gets its own copy of the compiled model, then stock's offscreen-buffer sizes and a fresh MjData."""
        compiled = _COMPILED.get(self.fullpath)
        if compiled is None:
            compiled = _COMPILED[self.fullpath] = mujoco.MjModel.from_xml_path(self.fullpath)
        model = copy.copy(compiled)  # mj_copyModel: every array copied, nothing shared with another env
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    # -- stepping -------------------------------------------------------------------------------------------
    def step(self, action):
        """Stock ``SawyerXYZEnv.step`` with the same operations in the same order, minus the wrapper calls."""
        if not self._set_task_called:
            raise RuntimeError("You must call env.set_task before using env.step")
        if self._fast_stale():
            self._fast_init()
        assert len(action) == 4, f"Actions should be size 4, got {len(action)}"
        self.set_xyz_action(action[:3])
        if self.curr_path_length >= self.max_path_length:
            raise ValueError("You must reset the env manually once truncate==True")
        model, data = self.model, self.data
        if model.nu != 2:
            self.do_simulation([action[-1], -action[-1]], n_frames=self.frame_skip)
        else:
            data.ctrl[:] = (action[-1], -action[-1])
            mujoco.mj_step(model, data, nstep=self.frame_skip)
            # stock also calls mj_rnePostConstraint here; it only fills cacc/cfrc_int/cfrc_ext, which no Metaworld
            # observation, reward or later step reads (the equivalence test covers all 50 tasks)
        self.curr_path_length += 1
        for site in self._target_site_config:
            self._set_pos_site(*site)
        if self._did_see_sim_exception:
            return super().step(action)  # never reached in 3.1.1 (nothing sets the flag); kept for safety
        mujoco.mj_forward(model, data)
        space = self.sawyer_observation_space  # a cached property
        obs = _clip(self._get_obs(), space.low, space.high)
        self._last_stable_obs = obs
        reward, info = self.evaluate_state(obs, action)
        truncate = self.curr_path_length == self.max_path_length
        return np.array(obs, dtype=np.float64), reward, False, truncate, info

    def set_xyz_action(self, action) -> None:
        """Stock: ``mocap_pos + delta`` clipped to the mocap box, written back, and the constant quaternion; the
        same element-wise operations on the one mocap body's row."""
        if self._fast_stale():
            self._fast_init()
        if not self._fast_one_mocap:
            return super().set_xyz_action(action)
        pos_delta = _clip(action, -1, 1) * self.action_scale
        mocap_pos = self._fast_mocap_pos
        mocap_pos[0] = _clip(mocap_pos[0] + pos_delta, self.mocap_low, self.mocap_high)
        self._fast_mocap_quat[:] = _MOCAP_QUAT

    @property
    def tcp_center(self) -> np.ndarray:
        if self._fast_stale():
            self._fast_init()
        site_xpos = self._fast_site_xpos
        return (site_xpos[self._fast_rfinger] + site_xpos[self._fast_lfinger]) / 2.0

    def get_endeff_pos(self) -> np.ndarray:
        if self._fast_stale():
            self._fast_init()
        return self._fast_xpos[self._fast_hand]

    def get_body_com(self, body_name: str) -> np.ndarray:
        """Stock (gymnasium's ``MujocoEnv``): ``data.body(name).xpos``, a view of the body's row; by cached id."""
        if self._fast_stale():
            self._fast_init()
        body = self._fast_bodies.get(body_name)
        if body is None:
            body = self._fast_bodies[body_name] = self.data.body(body_name).id
        return self._fast_xpos[body]

    def _site_id(self, name: str) -> int:
        if self._fast_stale():
            self._fast_init()
        site = self._fast_sites.get(name)
        if site is None:
            site = self._fast_sites[name] = self.data.site(name).id
        return site

    def _get_site_pos(self, site_name: str) -> np.ndarray:
        site = self._site_id(site_name)  # first: it makes the cached views on first use
        return self._fast_site_xpos[site].copy()

    def _set_pos_site(self, name: str, pos: np.ndarray) -> None:
        assert isinstance(pos, np.ndarray)
        assert pos.ndim == 1
        site = self._site_id(name)
        self._fast_site_xpos[site] = pos[:3]

    # -- contacts -------------------------------------------------------------------------------------------
    def touching_object(self, object_geom_id: int) -> bool:
        if self._fast_stale():
            self._fast_init()
        data = self.data
        if data.ncon == 0:
            return False
        contact = data.contact  # one wrapper, read once: each attribute access builds a new array
        lpad, rpad = self._fast_lpad, self._fast_rpad
        force = data.efc_force
        # stock: sum(efc_force[c.efc_address] for c in matching contacts), i.e. 0 + f1 + f2 + ... in contact order
        left_force = right_force = 0
        for (g1, g2), address in zip(contact.geom.tolist(), contact.efc_address.tolist()):
            if g1 == object_geom_id or g2 == object_geom_id:
                if g1 == lpad or g2 == lpad:
                    left_force += force[address]
                if g1 == rpad or g2 == rpad:
                    right_force += force[address]
        return 0 < left_force and 0 < right_force

    # -- observation ----------------------------------------------------------------------------------------
    def _get_curr_obs_combined_no_goal(self) -> np.ndarray:
        if self._fast_stale():
            self._fast_init()
        xpos = self._fast_xpos
        apart = xpos[self._fast_rclaw] - xpos[self._fast_lclaw]
        distance = math.sqrt(apart.dot(apart)) / 0.1
        obj_pos = self._get_pos_objects()
        obj_quat = self._get_quat_objects()
        n_pos, n_quat = len(obj_pos), len(obj_quat)
        if n_pos % 3 or n_quat % 4 or n_pos // 3 != n_quat // 4:
            return super()._get_curr_obs_combined_no_goal()
        obs = np.zeros(4 + self._obs_obj_max_len)
        obs[0:3] = xpos[self._fast_hand]
        obs[3] = min(max(distance, 0.0), 1.0) if distance == distance else distance
        for n in range(n_pos // 3):
            at = 4 + 7 * n
            obs[at:at + 3] = obj_pos[3 * n:3 * n + 3]
            obs[at + 3:at + 7] = obj_quat[4 * n:4 * n + 4]
        return obs

    def _get_obs(self) -> np.ndarray:
        goal = self._get_pos_goal()
        if self._partially_observable:
            goal = np.zeros_like(goal)
        current = self._get_curr_obs_combined_no_goal()
        obs = np.empty(len(current) + len(self._prev_obs) + len(goal))
        n, m = len(current), len(current) + len(self._prev_obs)
        obs[:n] = current
        obs[n:m] = self._prev_obs
        obs[m:] = goal
        self._prev_obs = current
        return obs

    # -- reset ----------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._fast_stale():
            self._fast_init()
        if seed is not None or not self._freeze_rand_vec or self._last_rand_vec is None:
            return super().reset(seed=seed, options=options)
        key = np.asarray(self._last_rand_vec, dtype=np.float64).tobytes()
        cached = self._fast_resets.get(key)
        if cached is None:
            obs, info = super().reset(seed=seed, options=options)
            self._fast_remember(key, obs, info)
            return obs, info
        self._fast_resets.move_to_end(key)
        state, model_fields, attributes, obs, info = cached
        for name, value in model_fields.items():
            getattr(self.model, name)[...] = value
        mujoco.mj_setState(self.model, self.data, state, _STATE_SPEC)
        for name, (kind, value) in attributes.items():
            if kind == "array":
                setattr(self, name, value.copy())
            elif kind == "copy":
                setattr(self, name, copy.deepcopy(value))
            else:
                setattr(self, name, value)
        return obs.copy(), copy.deepcopy(info)

    def _fast_remember(self, key: bytes, obs: np.ndarray, info: dict) -> None:
        mujoco.mj_getState(self.model, self.data, self._fast_state, _STATE_SPEC)
        attributes: dict[str, tuple[str, Any]] = {}
        for name, value in vars(self).items():
            if name.startswith("_fast_"):
                continue
            if isinstance(value, np.ndarray):
                # arrays owning their memory are values; views (into MjData, say) are kept as the same object
                attributes[name] = ("array", value.copy()) if value.flags.owndata else ("same", value)
            elif _is_plain(value):
                attributes[name] = ("same", value)
            elif isinstance(value, (list, tuple, dict)) and _all_plain(value):
                attributes[name] = ("copy", copy.deepcopy(value))
        model_fields = {name: getattr(self.model, name).copy() for name in _MODEL_FIELDS}
        self._fast_resets[key] = (self._fast_state.copy(), model_fields, attributes, obs.copy(), copy.deepcopy(info))
        while len(self._fast_resets) > _RESET_CACHE_SIZE:
            self._fast_resets.popitem(last=False)


def _all_plain(value: Any) -> bool:
    items = value.values() if isinstance(value, dict) else value
    return all(_is_plain(v) or (isinstance(v, np.ndarray) and v.flags.owndata) for v in items)


_FAST_CLASSES: dict[type, type] = {}


def _sawyer_bases() -> tuple[type, ...]:
    from metaworld.sawyer_xyz_env import SawyerXYZEnv

    return SawyerXYZEnv.__mro__


def fast_class(stock: type) -> type:
    """The fast subclass of a stock Metaworld task class (cached)."""
    fast = _FAST_CLASSES.get(stock)
    if fast is None:
        namespace: dict[str, Any] = {"__module__": __name__, "__doc__": f"{stock.__name__} with fast stepping.",
                                     "_stock_name": stock.__name__}
        replacements = _namespaces()
        seen: set[str] = set()
        for klass in stock.__mro__:
            for name, member in vars(klass).items():
                if name in seen:
                    continue
                seen.add(name)  # the member stock resolves ``name`` to
                mixin_member = vars(FastSawyerMixin).get(name)
                if mixin_member is not None and klass in _sawyer_bases():
                    continue  # the mixin replaces the base classes' version
                if not (klass.__module__.startswith("metaworld.") and isinstance(member, types.FunctionType)):
                    if mixin_member is not None:
                        namespace[name] = member  # a task class's own version beats the mixin's
                    continue
                fast_member = _rebound(member, replacements)
                if fast_member is not None:
                    namespace[name] = fast_member
                elif mixin_member is not None:
                    namespace[name] = member
        fast = type(f"Fast{stock.__name__}", (FastSawyerMixin, stock), namespace)
        _FAST_CLASSES[stock] = fast
    return fast
