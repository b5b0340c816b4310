"""Best-policy files (``best/<k>_<task>.npz``), read and checked: what ``evaluate``, the policy server and bringup's
``--serve`` load.

    format 2 (written since runs had run folders): format_version, task, architecture, activation, params, fitness,
              success, generation, individual_id, run_id
    format 1 (earlier): the same without format_version, individual_id, run_id

Every check names the file and the problem (:class:`PolicyFileError`); nothing is half-loaded.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.tasks import COMPLEXITY, mlp_shape_problem
from ..policy import ACTIVATIONS, PhasePolicy, Policy, make_policy
from ..policy.mlp import param_count
from ..policy.phase import shape_problem as phase_shape_problem
from ..runlog import RunPaths

POLICY_FORMAT = 2
"""The version this code writes; it reads every version up to it."""
REQUIRED = ("task", "architecture", "activation", "params")


class PolicyFileError(ValueError):
    """A policy file that cannot be served or judged: the message names the file and the problem."""


@dataclass(frozen=True)
class PolicyFile:
    path: Path
    format_version: int
    index: int
    """The task's index in its run's task list (from the file name ``<k>_<task>.npz``)."""
    task: str
    architecture: tuple[int, ...]
    activation: str
    params: np.ndarray
    fitness: float
    success: float
    generation: int
    run_id: str

    def policy(self) -> Policy:
        return make_policy(self.architecture, self.params, self.activation)


def policy_problem(task: str, arch, params: np.ndarray, activation: str,
                   individuals: int = 1) -> tuple[str, str] | None:
    """The one check of policies, wherever they come from (a lease's individuals, a best-policy message, a policy
    file): a known task, a Metaworld policy MLP (Table I's or the widths of a run's ``hidden_layers``), the parameter
    count of ``individuals`` such policies, finite values, a known activation. What is wrong, as a reason
    (``unknown_task``, ``bad_architecture``, ``wrong_length``, ``non_finite``, ``bad_activation``) and a text; None
    when nothing is."""
    if task not in COMPLEXITY:
        return "unknown_task", f"unknown task {task[:80]!r}"
    arch = tuple(int(a) for a in arch)
    shape = mlp_shape_problem(arch)
    if shape or individuals < 1:
        return "bad_architecture", shape or "no individuals"
    need = individuals * param_count(arch)
    if params.ndim != 1 or params.size != need:
        return "wrong_length", (f"{params.size} parameters, architecture {list(arch)} needs {need}"
                                + (f" for {individuals} individuals" if individuals > 1 else ""))
    if not np.all(np.isfinite(params)):
        return "non_finite", "NaN or Inf parameters"
    if activation not in ACTIVATIONS:
        return "bad_activation", f"unknown activation {activation[:20]!r} (known: {', '.join(ACTIVATIONS)})"
    if activation == PhasePolicy.activation and (shape := phase_shape_problem(arch)):
        return "bad_architecture", shape
    return None


def check_policy(task: str, arch: tuple[int, ...], params: np.ndarray, activation: str) -> str | None:
    """What is wrong with one policy, in words (None: nothing): :func:`policy_problem`'s text."""
    problem = policy_problem(task, arch, params, activation)
    return None if problem is None else problem[1]


def load_policy(path: str | Path, index: int | None = None) -> PolicyFile:
    """One best-policy file, checked; ``index`` defaults to the ``<k>_`` prefix of its name (0 without one)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise PolicyFileError(f"{path}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise PolicyFileError(f"{path}: not a readable .npz policy file ({type(exc).__name__}: {exc})") from None
    missing = [name for name in REQUIRED if name not in fields]
    if missing:
        raise PolicyFileError(f"{path}: not a best-policy file (no {', '.join(missing)})")
    version = int(fields["format_version"]) if "format_version" in fields else 1
    if version > POLICY_FORMAT:
        raise PolicyFileError(f"{path}: format version {version} is newer than this amfea_ros reads "
                              f"(up to {POLICY_FORMAT}); upgrade amfea_ros")
    task = str(fields["task"])
    arch = tuple(int(a) for a in np.asarray(fields["architecture"]).ravel())
    params = np.asarray(fields["params"], dtype=np.float64).ravel() if fields["params"].dtype.kind == "f" else \
        np.asarray([np.nan])
    activation = str(fields["activation"])
    problem = check_policy(task, arch, params, activation)
    if problem:
        raise PolicyFileError(f"{path}: {problem}")
    name_index, _, name_task = path.stem.partition("_")
    if name_task and name_index.isdigit() and name_task != task:
        raise PolicyFileError(f"{path}: the file name says task {name_task}, the file holds {task}")
    if index is None:
        index = int(name_index) if name_task and name_index.isdigit() else 0

    def number(name: str, default: float) -> float:
        return float(fields[name]) if name in fields else default

    return PolicyFile(path, version, index, task, arch, activation, params, number("fitness", float("nan")),
                      number("success", float("nan")), int(number("generation", -1)),
                      str(fields["run_id"]) if "run_id" in fields else "")


@dataclass(frozen=True)
class Served:
    """What a path to serve or judge holds: its policies, the task list of their run, and the run's folder."""

    policies: list[PolicyFile]
    tasks: list[str]
    run_dir: Path | None
    config: dict | None

    def held_out_defaults(self) -> tuple[int, int]:
        """The run's own held-out seed and episodes (the settings' defaults without a run)."""
        from ..settings import SPECS

        evaluation = (self.config or {}).get("evaluation", {})
        seed = int(evaluation.get("held_out_seed", SPECS["held_out_seed"].default))
        episodes = int(evaluation.get("held_out_episodes") or SPECS["held_out_episodes"].default)
        return seed, episodes

    def held_out_jobs(self, seed: int, episodes: int, fast: bool = True) -> list:
        """One :class:`amfea_ros.envs.held_out.HeldOutJob` per policy, keyed by its task index."""
        from ..envs.held_out import HeldOutJob

        return [HeldOutJob.of(p.index, self.tasks, p.index, seed, p.architecture, p.params, p.activation, episodes,
                              fast=fast)
                for p in self.policies]


def load_policies(path: str | Path) -> Served:
    """A run folder, its ``best/`` folder, or one best-policy ``.npz``: every policy file, checked (the first bad one
    raises PolicyFileError naming it), with the run's task list (from its config.json, else the files')."""
    path = Path(path)
    if not path.exists():
        raise PolicyFileError(f"{path}: no such run folder or policy file")
    if path.is_file():
        files = [path]
        run_dir = path.parent.parent if path.parent.name == "best" else None
    else:
        best = RunPaths(path).best if RunPaths(path).best.is_dir() else path
        files = sorted(best.glob("*.npz"))
        run_dir = best.parent if best.name == RunPaths.BEST else None
        if not files:
            raise PolicyFileError(f"{path}: no best-policy files (best/<k>_<task>.npz) in it")
    policies = [load_policy(f) for f in files]
    config = None
    if run_dir is not None and RunPaths(run_dir).config.exists():
        try:
            config = json.loads(RunPaths(run_dir).config.read_text())
        except (OSError, ValueError) as exc:
            raise PolicyFileError(f"{RunPaths(run_dir).config}: unreadable ({exc})") from None
    tasks = run_tasks(config) if config is not None else None
    if tasks is None:
        if path.is_file():
            tasks = [policies[0].task]
            policies = [PolicyFile(**{**policies[0].__dict__, "index": 0})]
        else:
            tasks = [p.task for p in sorted(policies, key=lambda p: p.index)]
    for p in policies:
        if p.index >= len(tasks) or tasks[p.index] != p.task:
            held = tasks[p.index] if p.index < len(tasks) else "absent"
            raise PolicyFileError(f"{p.path}: task {p.index} of its run is {held}, the file holds {p.task}")
    indices = [p.index for p in policies]
    if len(set(indices)) != len(indices):
        raise PolicyFileError(f"{path}: two policy files for the same task index")
    return Served(sorted(policies, key=lambda p: p.index), tasks, run_dir, config)


def run_tasks(config: dict) -> list[str] | None:
    from ..core.tasks import resolve_tasks

    try:
        return resolve_tasks(config["run"]["tasks"])
    except (KeyError, ValueError):
        return None
