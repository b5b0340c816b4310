"""Test tiers from what a test uses (applied as markers by conftest.py):

- ``ros``: the test (or a fixture or module helper it calls) uses rclpy, the ROS test helpers, the nodes, or starts
  a process of the suite (a command line naming bringup, a node or the ros2 CLI);
- ``metaworld``: otherwise, it uses Metaworld, MuJoCo, the envs package, the runner or the evaluation commands;
- ``unit``: neither. ``make test-fast`` runs this tier, with rclpy, Metaworld and MuJoCo made unimportable, so that a
  test placed here wrongly fails instead of running slowly.
"""

from __future__ import annotations

import importlib.abc
import inspect
import sys
import types
from pathlib import Path

TIERS = ("unit", "metaworld", "ros")
TESTS = str(Path(__file__).resolve().parent)
ROS_MODULES = ("rclpy", "ros_helpers", "ros_probe", "ros_fuzz", "amfea_ros.nodes", "amfea_ros.transport.messages",
               "amfea_ros.transport.convert", "amfea_ros.tools.build_interfaces", "launch", "ros2cli", "rcl_interfaces")
METAWORLD_MODULES = ("metaworld", "mujoco", "gymnasium", "amfea_ros.envs", "amfea_ros.runner", "amfea_ros.evaluate",
                     "amfea_ros.video",
                     "amfea_ros.orchestration.jobs", "amfea_ros.experiments.runs", "amfea_ros.experiments.cli",
                     "amfea_ros.orchestration.rundir", "benchmarks.policy_ceiling", "benchmarks.reach_diagnosis")
METAWORLD_EXACT = ("amfea_ros.experiments",)
"""Packages whose own functions run Metaworld (``experiments.main run``), not all of whose modules do."""
ROS_WORDS = ("amfea_ros.nodes", "bringup", "ros2", "launch_scripts")
METAWORLD_WORDS = ("amfea_ros.runner", "amfea_ros.evaluate", "amfea_ros.experiments", "make demo", "make test")
BLOCKED = ("rclpy", "metaworld", "mujoco")
"""What the unit tier may not import."""


def _under(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _is_helper(obj) -> bool:
    """A module of the tests folder (helpers, fixtures), scanned function by function where a test calls it."""
    return isinstance(obj, types.ModuleType) and str(getattr(obj, "__file__", "")).startswith(TESTS)


def _codes(code: types.CodeType):
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _codes(const)


class _Scan:
    def __init__(self, module: types.ModuleType) -> None:
        self.module, self.seen, self.tier = module, set(), 0

    def mark(self, name: str) -> None:
        if name in METAWORLD_EXACT:
            self.tier = max(self.tier, 1)
        if _under(name, ROS_MODULES):
            self.tier = 2
        elif _under(name, METAWORLD_MODULES):
            self.tier = max(self.tier, 1)

    def function(self, fn) -> None:
        fn = inspect.unwrap(fn)
        code = getattr(fn, "__code__", None)
        if code is None or code in self.seen:
            return
        self.seen.add(code)
        for c in _codes(code):
            for const in c.co_consts:
                if isinstance(const, str):
                    if any(w in const for w in ROS_WORDS):
                        self.tier = 2
                    elif any(w in const for w in METAWORLD_WORDS):
                        self.tier = max(self.tier, 1)
            helpers = [m for m in (getattr(self.module, n, None) for n in c.co_names) if _is_helper(m)]
            for name in c.co_names:  # globals and attributes used, and modules imported inside the function
                self.mark(name)
                self.value(getattr(self.module, name, None))
                for helper in helpers:  # helper.name(...): the helper module's function, scanned in its module
                    fn = getattr(helper, name, None)
                    if inspect.isfunction(fn):
                        inner = _Scan(helper)
                        inner.seen = self.seen
                        inner.function(fn)
                        self.tier = max(self.tier, inner.tier)

    def value(self, obj) -> None:
        if obj is None:
            return
        if isinstance(obj, types.ModuleType):
            self.mark(obj.__name__)
            return
        home = getattr(obj, "__module__", None) or ""
        self.mark(home)
        if home == self.module.__name__ and (inspect.isfunction(obj) or inspect.isclass(obj)):
            for member in ([obj] if inspect.isfunction(obj) else vars(obj).values()):
                if inspect.isfunction(member):
                    self.function(member)


def tier_of(item) -> str:
    """The tier of one collected test item."""
    scan = _Scan(item.module)
    scan.function(item.function)
    for defs in item._fixtureinfo.name2fixturedefs.values():
        for fixturedef in defs:
            fn = fixturedef.func
            module = sys.modules.get(getattr(fn, "__module__", ""), None)
            if module is not None:
                inner = _Scan(module)
                inner.function(fn)
                scan.tier = max(scan.tier, inner.tier)
    return TIERS[scan.tier]


class Guard:
    """While a unit-tier test runs: rclpy, Metaworld and MuJoCo may not be imported anew, a ROS context may not be
    initialised and no MuJoCo scene may be built (a test placed in the unit tier wrongly fails, saying so)."""

    class _Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path, target=None):
            if _under(fullname, BLOCKED):
                _refuse(f"import {fullname}")
            return None

    def __enter__(self):
        self.finder, self.undo = self._Finder(), []
        sys.meta_path.insert(0, self.finder)
        rclpy = sys.modules.get("rclpy")
        if rclpy is not None:
            self._patch(rclpy, "init")
        mujoco_env = sys.modules.get("gymnasium.envs.mujoco.mujoco_env")
        if mujoco_env is not None:
            self._patch(mujoco_env.MujocoEnv, "_initialize_simulation")
        return self

    def _patch(self, owner, name):
        self.undo.append((owner, name, getattr(owner, name)))
        setattr(owner, name, lambda *a, **k: _refuse(f"{getattr(owner, '__name__', owner)}.{name}"))

    def __exit__(self, *exc):
        sys.meta_path.remove(self.finder)
        for owner, name, value in reversed(self.undo):
            setattr(owner, name, value)


def _refuse(what: str):
    raise RuntimeError(f"{what} in a test of the unit tier: it belongs to another tier (tests/tiers.py)")
