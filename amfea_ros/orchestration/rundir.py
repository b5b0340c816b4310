"""The run directory: everything a run writes, in one place, for the runner, the evolver node and the experiments.

    <output_dir>/config.json          the settings tree of the run, and its identity (run id, starts, what produced it)
    <output_dir>/run_log.jsonl        one record per generation (amfea_ros.runlog), flushed every generation
    <output_dir>/checkpoint.npz       the engine state (+ checkpoint.json); every checkpoint_every generations, at the
                                      end and on a stop
    <output_dir>/best/<k>_<task>.npz  the best policy of every task, rewritten whenever it changes
    <output_dir>/summary.json         the outcome, written on every stop: "complete" true at the end, false (with
                                      "stopped": why) when the run was interrupted or failed
    <output_dir>/.lock                held by the one process that runs in the folder

Every file is written atomically (a temporary file, then a rename): a kill at any moment leaves each file whole.

Before anything is written, :func:`claim` decides whether this process may run in the folder: the default is a new
folder under ``runs/``; a folder that holds a run is refused unless ``resume`` or ``overwrite`` is set; a folder
another process runs in is refused; a resumed run takes its settings from its own config.json.
"""

from __future__ import annotations

import json
import os
import platform
import secrets
import shutil
import socket
import subprocess
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from ..core import AMFEA, load_engine
from ..core.state import EngineState, atomic_write
from ..runlog import RunLog, RunPaths
from ..settings import RUN_SECTIONS, SPECS, Settings
from .locks import FileLock, Locked
from .policyfile import POLICY_FORMAT
from .timing import Stopwatch, process_started_at

RUNS_ROOT = Path("runs")
"""Where runs go when no output_dir is given (relative to the working directory)."""
LATEST = "latest"
"""``runs/latest``: a symlink to the newest run folder."""
RUN_FILES = RunPaths.all_names()
"""What a run writes into its folder (``--overwrite`` deletes these, and nothing else)."""
HOLDS_RUN = RunPaths.holding_a_run()
READY = "evolver ready"
"""The evolver's log line once it holds its namespace and folder (bringup starts the evaluators on it)."""
NOT_COMPARED = frozenset({"generations"})
"""A resumed run may be extended to more generations."""
COMPARED = frozenset(name for name, spec in SPECS.items() if spec.section in RUN_SECTIONS and spec.results)
"""The settings a run's results depend on: what a resumed run, and a committed result, are compared on."""


def setting_differences(recorded: dict, now: dict, names, verb: str) -> list[str]:
    """"name: recorded x, <verb> y" for each of ``names`` that both hold with different values, sorted by name."""
    return [f"{name}: recorded {recorded[name]!r}, {verb} {now[name]!r}" for name in sorted(names)
            if name in recorded and name in now and recorded[name] != now[name]]


class RunDirError(ValueError):
    """This process may not run in the folder (or cannot write it): the message says why and what to do."""


# -- where a run goes ------------------------------------------------------------------------------------------------
def run_name(settings: Settings, when: float | None = None) -> str:
    """``<YYYYmmdd-HHMMSS>_<tasks>_s<seed>``: a suite's name or the first task and how many more."""
    tasks = settings.run.tasks
    names = settings.run.task_list
    label = tasks if "," not in tasks else names[0] + (f"+{len(names) - 1}" if len(names) > 1 else "")
    return f"{time.strftime('%Y%m%d-%H%M%S', time.localtime(when))}_{label}_s{settings.run.seed}"


def new_run_folder(settings: Settings, root: Path = RUNS_ROOT) -> Path:
    """Create a new, empty run folder under ``root`` (``-2``, ``-3``, ... when the name is taken) and point
    ``root/latest`` at it."""
    root.mkdir(parents=True, exist_ok=True)
    base = run_name(settings)
    for n in range(1, 1000):
        path = root / (base if n == 1 else f"{base}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        point_latest(root, path)
        return path.resolve()
    raise RunDirError(f"no free run folder name under {root} for {base}")


def point_latest(root: Path, path: Path) -> None:
    """``root/latest`` -> ``path``, replaced atomically; a real folder of that name (an earlier version's run) is left
    alone, as is a file system without symlinks."""
    latest = root / LATEST
    if latest.exists() and not latest.is_symlink():
        return
    tmp = root / f".{LATEST}.{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(path.name)
        os.replace(tmp, latest)
    except OSError:
        tmp.unlink(missing_ok=True)


def discard_new_folder(path: Path, root: Path = RUNS_ROOT) -> bool:
    """Remove a run folder made by :func:`new_run_folder` that no run was recorded in (its start was refused), and
    point ``root/latest`` back at the newest remaining run; whether it was removed."""
    if holds_run(path) or not path.is_dir():
        return False
    shutil.rmtree(path)
    remaining = sorted((p for p in root.iterdir() if p.is_dir() and not p.is_symlink() and p.name != LATEST),
                       key=lambda p: p.stat().st_mtime)
    latest = root / LATEST
    if remaining:
        point_latest(root, remaining[-1])
    elif latest.is_symlink():
        latest.unlink()
    return True


def holds_run(path: Path) -> bool:
    return any((path / name).exists() for name in HOLDS_RUN)


def recorded_settings(path: Path) -> Settings | None:
    config = RunPaths(path).config
    if not config.exists():
        return None
    try:
        return Settings.from_dict(json.loads(config.read_text()))
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{config} cannot be read ({exc}); resume needs the run's own settings") from exc


def reconcile(recorded: Settings, requested: Settings, given: frozenset[str]) -> Settings:
    """The settings of a resumed run: the recorded ones, with the given settings that cannot change results (and
    ``generations``) taken from the request. A given setting that changes results must agree with the recording;
    otherwise RunDirError names every one that differs, with both values."""
    new = requested.flat()
    differ = setting_differences(recorded.flat(), new, given & (COMPARED - NOT_COMPARED), "given")
    if differ:
        raise RunDirError(f"the run in {requested.run.output_dir} was recorded with other settings ("
                          + "; ".join(differ) + "); resume with the recorded values (give none: --resume "
                          "--output-dir DIR alone continues it), or start a new run")
    from_request = {"output_dir", "resume", "overwrite"}  # where and how this start runs
    from_request |= {name for name, spec in SPECS.items() if spec.section not in RUN_SECTIONS}  # execution
    from_request |= {name for name in given if not SPECS[name].results or name in NOT_COMPARED}
    return recorded.updated(**{name: new[name] for name in from_request})


def claim(settings: Settings, given: frozenset[str] | None = None, *, root: Path = RUNS_ROOT) -> tuple[
        Settings, FileLock]:
    """Decide, before anything of the run is written, that this process runs in its folder, and lock it: the
    settings to run with (a resumed run's from its config.json) and the folder's lock (held until released or the
    process ends). RunDirError says why not: a folder that holds a run without resume or overwrite, a folder in use,
    a folder that cannot be written, settings that disagree with a resumed run's recording. ``given``: the settings
    the user gave (None: every setting, as a library caller passing a whole tree does)."""
    given = frozenset(SPECS) if given is None else given
    if not settings.run.output_dir:
        settings = settings.updated(output_dir=str(new_run_folder(settings, root)))
    path = Path(settings.run.output_dir).resolve()
    settings = settings.updated(output_dir=str(path))
    if path.exists() and not path.is_dir():
        raise RunDirError(f"the output folder {path} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        lock = FileLock(path / ".lock", f"run folder {path}").acquire(role="run")
    except Locked as exc:
        raise RunDirError(f"{exc}: one process runs in a folder at a time") from None
    except OSError as exc:
        raise RunDirError(f"cannot write the output folder {path}: {exc.strerror or exc}") from None
    try:
        probe = path / f".write-probe.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        lock.release()
        raise RunDirError(f"cannot write the output folder {path}: {exc.strerror or exc}") from None
    try:
        settings = _settle(settings, path, given)
    except BaseException:
        lock.release()
        raise
    return settings, lock


def _settle(settings: Settings, path: Path, given: frozenset[str]) -> Settings:
    run = settings.run
    if not holds_run(path):
        return settings
    if run.resume:
        recorded = recorded_settings(path)
        return settings if recorded is None else reconcile(recorded, settings, given)
    if run.overwrite:
        for name in RUN_FILES:
            target = path / name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            else:
                target.unlink(missing_ok=True)
        return settings.updated(overwrite=False)
    raise RunDirError(f"{path} already holds a run: --resume continues it, --overwrite replaces it (or leave out "
                      f"--output-dir for a new folder)")


# -- what produced a run ---------------------------------------------------------------------------------------------
def produced_by() -> dict:
    """The versions that produced a run: amfea_ros (and its commit, in a git checkout), Metaworld, MuJoCo, numpy,
    Python."""
    def version(package: str) -> str | None:
        try:
            return metadata.version(package)
        except metadata.PackageNotFoundError:
            return None

    info = {name: version(name) for name in ("amfea_ros", "metaworld", "mujoco", "numpy")}
    info["python"] = platform.python_version()
    try:
        root = Path(__file__).resolve().parents[1]
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            info["amfea_ros_commit"] = commit.stdout.strip() + ("+modified" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def write_json(path: Path, data: dict) -> None:
    atomic_write(path, lambda f: f.write(json.dumps(data, indent=1).encode()))


class RunDirectory:
    """The files of one run. :meth:`open` starts or resumes it; :meth:`record` logs a generation, rewrites the best
    policies that changed and checkpoints on the run's cadence; :meth:`write_summary` ends it (or records a stop)."""

    def __init__(self, settings: Settings, lock: FileLock | None = None) -> None:
        self.settings = settings
        self.lock = lock
        self.path = Path(settings.run.output_dir)
        self.paths = RunPaths(self.path)
        self.log = RunLog(self.paths.log)
        self.identity: dict = {}
        self._written_best: dict[int, tuple] = {}
        self._last_logged: int | None = None  # the generation of the log's last record
        self.writing = Stopwatch()  # the run's writes after open(): records' lines, best policies, checkpoints
        self.learner = None  # a run's learner (amfea_ros.learn.guide.CriticGuide): saved with every checkpoint

    @property
    def checkpoint_path(self) -> Path:
        return self.paths.checkpoint

    @property
    def run_id(self) -> str:
        return self.identity["run_id"]

    @property
    def start(self) -> int:
        return self.identity["starts"]

    def open(self, run_id: str | None = None) -> AMFEA | None:
        """Record the settings and identity, and return, with ``resume``, the checkpointed engine (the run log is
        cut back to the checkpoint's generation), or None for a fresh run, whose engine the caller builds
        (:func:`.envs.engines.new_engine`). The folder must have been claimed (:func:`claim`). ``run_id``: a fresh
        run's id (default: a new one); a resumed run keeps its own."""
        self.path.mkdir(parents=True, exist_ok=True)
        previous = peek_identity(self.path)
        resuming = self.settings.run.resume and previous is not None
        ckpt = self.checkpoint_path
        engine = None
        if resuming and ckpt.with_suffix(".npz").exists():
            engine = load_engine(ckpt)
            tasks = self.settings.run.task_list
            if engine.task_names != tasks:
                raise RunDirError(f"checkpoint tasks {engine.task_names} differ from the recorded {tasks}")
            engine.config = self.settings.algorithm  # a resumed run may be extended to more generations
        self.identity = {
            "run_id": previous["run_id"] if resuming else (run_id or new_run_id(self.settings)),
            "starts": previous["starts"] + 1 if resuming else 1,
            "created": previous["created"] if resuming else time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "produced_by": [*(previous["produced_by"] if resuming else []), produced_by()],
            "started_at": [*(previous.get("started_at", []) if resuming else []), process_started_at()],
        }
        settings = self.settings.to_dict()  # where the run is, relative to its folder: no path of this machine
        write_json(self.paths.config, {**settings, "run": {**settings["run"], "output_dir": "."},
                                       "identity": self.identity})
        if engine is None:
            self.log.truncate(-1)
            return None
        self.log.truncate(engine.generation if engine.population is not None else -1)
        records = self.log.records()
        self._last_logged = records[-1]["generation"] if records else None
        if engine.population is not None:
            self.write_best_policies(engine)
        return engine

    def final_record_to_redo(self, engine: AMFEA) -> dict | None:
        """A finished run's last record when a stop cut its final validation or held-out evaluation short (the
        record went into the log without them): the caller evaluates what is missing and records it again."""
        if not engine.done or self._last_logged != engine.generation:
            return None
        last = self.log.records()[-1]
        ev = self.settings.evaluation
        if (ev.held_out_episodes and last.get("held_out_episodes") != ev.held_out_episodes) or (
                ev.validation_candidates and ("validation_rank" not in last or not engine.state.deployed)):
            return last
        return None

    def record(self, engine: AMFEA, record: dict) -> None:
        """Append a generation's record; rewrite the best policies that changed; checkpoint every
        ``checkpoint_every`` generations and at the end. A record of the generation the log ends with replaces it
        (its final evaluation, done after a resume). The record says when it was written and how long the previous
        one took to write (``recorded_at``, ``write_time``: the checkpoint comes after the line it belongs to)."""
        record.update(recorded_at=time.time(), write_time=self.writing.take())
        with self.writing:
            if record["generation"] == self._last_logged:  # one atomic rewrite: never a log without the generation
                self.log.truncate(record["generation"] - 1, then=record)
            else:
                self.log.append(record)
            self._last_logged = record["generation"]
            self.write_best_policies(engine)
            if self.checkpoints(engine, record):
                self.checkpoint(engine)

    def checkpoints(self, engine: AMFEA, record: dict) -> bool:
        """Whether :meth:`record` checkpoints with ``record``: every ``checkpoint_every`` generations and at the end."""
        return record["generation"] % self.settings.run.checkpoint_every == 0 or engine.done

    def checkpoint(self, engine: AMFEA) -> Path:
        """The engine's state, and the learner's before it (the engine's .npz commits both)."""
        if self.learner is not None:
            self.learner.save(engine.generation)
        path = engine.save(self.checkpoint_path)
        if self.learner is not None:
            self.learner.prune(engine.generation)
        return path

    def write_best_policies(self, engine: AMFEA) -> Path:
        """``best/<k>_<task>.npz`` for every task whose best changed since the last write (each file atomically):
        format version, task, architecture, activation, flat params, fitness, success, generation, run id."""
        out = self.paths.best
        out.mkdir(parents=True, exist_ok=True)
        for k, task in enumerate(engine.task_names):
            b = engine.best(k)
            key = (b["individual_id"], b["fitness"])
            if self._written_best.get(k) == key:
                continue
            arrays = dict(format_version=POLICY_FORMAT, task=task, architecture=np.array(engine.space.architectures[k]),
                          activation=self.settings.space.activation, params=b["params"], fitness=b["fitness"],
                          success=b["success"], generation=engine.generation,
                          individual_id=b["individual_id"], run_id=self.identity.get("run_id", ""))
            atomic_write(out / f"{k:02d}_{task}.npz", lambda f, a=arrays: np.savez(f, **a))
            self._written_best[k] = key
        return out

    def write_summary(self, engine: AMFEA, *, complete: bool = True, stopped: str | None = None, **extra) -> dict:
        """Write the best policies and ``summary.json``: of a finished run (``complete``), or of a stop (``stopped``:
        ``interrupted``, ``error: ...``), where a held-out evaluation the stop cut short is missing, never a number.
        Returns the summary."""
        has_population = engine.population is not None
        if has_population:
            with self.writing:
                self.write_best_policies(engine)
        bests = [engine.best(k) for k in range(engine.num_tasks)] if has_population else []
        records = self.log.records()
        last = records[-1] if records else {}
        training = float(np.mean([b["success"] for b in bests])) if bests else None
        summary = {
            "complete": complete,
            **({} if complete else {"stopped": stopped or "interrupted"}),
            "run_id": self.identity.get("run_id"),
            "starts": self.identity.get("starts"),
            "generations": engine.generation if has_population else None,
            "generations_planned": engine.config.generations,
            "tasks": engine.task_names,
            "held_out_success": last.get("held_out_success"),
            "held_out_success_per_task": last.get("held_out_success_per_task"),
            "held_out_episodes": last.get("held_out_episodes", 0),
            **{key: last[key] for key in ("held_out_success_by_fitness", "validation_rank") if key in last},
            "training_success": training,
            "best_fitness": [b["fitness"] for b in bests],
            "best_success": [b["success"] for b in bests],
            "env_steps_total": engine.env_steps_total,
            "held_out_env_steps_total": sum(r.get("held_out_env_steps", 0) for r in records),
            "write_time": self.writing.total,  # this start's writes of the run folder, the summary's own aside
            "run_log": RunPaths.LOG,  # relative to the run folder
            "best_policies": RunPaths.BEST,
            **extra,
        }
        write_json(self.paths.summary, summary)
        return {**summary, "output_dir": str(self.path)}

    def update_summary(self, **fields) -> str | None:
        """Replace some fields of the summary already written (the evolver's rejections while it lingered); what
        went wrong, if the summary could not be read or written (it then stays as it was)."""
        path = self.paths.summary
        try:
            write_json(path, {**json.loads(path.read_text()), **fields})
        except (OSError, ValueError) as exc:
            return str(exc)
        return None

    def stop(self, engine: AMFEA, reason: str, **extra) -> dict | None:
        """On a stop before the end: checkpoint where the run stands and write a summary saying so (each step
        attempted even when an earlier one fails, e.g. on a full disk; the last good files stay whole)."""
        summary = None
        try:
            if self.learner is None or not self.learner.busy:  # (a learner mid-update: the last checkpoint stands)
                self.checkpoint(engine)
        except OSError:
            pass  # the previous checkpoint stays whole (atomic writes)
        try:
            summary = self.write_summary(engine, complete=False, stopped=reason, **extra)
        except OSError:
            pass
        return summary

    def release(self) -> None:
        if self.lock is not None:
            self.lock.release()


def checkpoint_generation(path: Path) -> int | None:
    """The generation of the checkpoint in run folder ``path``, read from its commit point (the .npz's embedded
    meta); None where no checkpoint was written."""
    npz = RunPaths(path).checkpoint_npz
    if not npz.exists():
        return None
    return int(EngineState.load(RunPaths(path).checkpoint)[1]["generation"])


def peek_identity(path: Path) -> dict | None:
    """The identity recorded in a run folder's config.json (run id, starts, ...), read only; None without one."""
    config = RunPaths(path).config
    if not config.exists():
        return None
    try:
        data = json.loads(config.read_text())
    except (OSError, ValueError):
        return None
    identity = data.get("identity")
    if identity is None:  # a run recorded before runs had an identity: it gets one now
        seed = data.get("run", {}).get("seed", 0)
        return {"run_id": f"{socket.gethostname()}-s{seed}-{secrets.token_hex(3)}", "starts": 1, "created": None,
                "produced_by": []}
    return identity


def new_run_id(settings: Settings) -> str:
    return f"{socket.gethostname()}-s{settings.run.seed}-{time.strftime('%Y%m%d%H%M%S')}-{secrets.token_hex(3)}"
