"""The run log: one JSON object per generation in ``run_log.jsonl``, loadable with pandas.

    import pandas as pd
    df = pd.read_json("out/run_log.jsonl", lines=True)      # one row per generation, list-valued columns
    long = amfea_ros.runlog.per_task_frame("out/run_log.jsonl")  # one row per (generation, task)
"""

from __future__ import annotations

import json
import os
from pathlib import Path

TIMINGS = {
    "train_time": "the generation's ask (offspring built) and tell (selection, RMP update)",
    "eval_time": "from the generation's first job or lease out to its last result in, the tell aside",
    "wall_time": "from the start of the run's loop (this start: engine built, folder open) to this record",
    "held_out_time": "the held-out evaluation after the generation",
    "validation_time": "the validation after the last generation",
    "learner_time": "a learner's update after the generation",
    "episode_time": "the generation's training episodes, summed over the workers that ran them, each by its own "
                    "clock (the runner's pool; an evaluator node logs its own total as it exits)",
    "validation_episode_time": "the validation's episodes, summed over workers",
    "held_out_episode_time": "the held-out evaluation's episodes, summed over workers",
    "write_time": "writing the previous record into the run folder (its line, best policies, checkpoint)",
    "transport_time": "the evolver's leases built, signed and sent, and its results' MACs checked",
    "evaluator_wait_time": "from the evolver's ask to its first lease out (no evaluator ready)",
    "recorded_at": "when the record was written, seconds since the epoch",
}
"""The fields that measure wall-clock time, in seconds, and what each measures (a field is there where its path
measures it: the evolver has no pool, the runner no leases). ``benchmarks/run_profile.py`` splits a run's wall time
by them."""
TIMING_KEYS = tuple(TIMINGS)
DEPLOYMENT_KEYS = TIMING_KEYS + ("faults", "evaluators", "reassigned", "rejected", "evaluations_by_evaluator")
"""Fields that describe how a run was executed (timing, evaluator processes); every other field of a record is a
deterministic function of the seed and settings."""

class RunPaths:
    """The files of a run folder, by what they hold: the one place their names are spelled
    (:mod:`amfea_ros.orchestration.rundir` says what each holds and when it is written)."""

    CONFIG, LOG, SUMMARY, BEST, FIGURES = "config.json", "run_log.jsonl", "summary.json", "best", "figures"
    VIDEOS, LEARNER = "videos", "learner"
    CHECKPOINT = "checkpoint"
    """The engine state's stem: ``checkpoint.npz`` (the commit point) and ``checkpoint.json`` (a readable copy)."""
    PIDS, KEY = "pids.json", "run.key"
    PROCESS_FILES = ("logs", PIDS, "ros_log", KEY)
    """What bringup's suite writes beside the run: process logs, PIDs, ROS logs, the run's key."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    config = property(lambda self: self.root / self.CONFIG)
    log = property(lambda self: self.root / self.LOG)
    summary = property(lambda self: self.root / self.SUMMARY)
    best = property(lambda self: self.root / self.BEST)
    figures = property(lambda self: self.root / self.FIGURES)
    videos = property(lambda self: self.root / self.VIDEOS)
    learner = property(lambda self: self.root / self.LEARNER, doc="a learner's agents and replay buffer")
    pids = property(lambda self: self.root / self.PIDS)
    checkpoint = property(lambda self: self.root / self.CHECKPOINT, doc="the stem; .npz and .json beside")
    checkpoint_npz = property(lambda self: self.root / f"{self.CHECKPOINT}.npz")
    checkpoint_json = property(lambda self: self.root / f"{self.CHECKPOINT}.json")

    @classmethod
    def holding_a_run(cls) -> tuple[str, ...]:
        """The names whose presence means a folder holds a run."""
        return (cls.CONFIG, cls.LOG, f"{cls.CHECKPOINT}.json", f"{cls.CHECKPOINT}.npz", cls.SUMMARY)

    @classmethod
    def all_names(cls) -> tuple[str, ...]:
        """Everything a run writes into its folder (``--overwrite`` deletes these, and nothing else)."""
        return (*cls.holding_a_run(), cls.BEST, cls.FIGURES, cls.VIDEOS, *cls.PROCESS_FILES)


def env_steps_per_s(record: dict) -> float:
    """A generation's evaluation throughput: its env steps over its evaluation phase."""
    return record["env_steps"] / max(record.get("eval_time", 0.0), 1e-9)


def progress_line(record: dict, generations: int | None = None) -> str:
    """The one line a generation is reported by (the runner, bringup, the evolver's log): its number (of
    ``generations``), training success per task (``#`` succeeded on the generation's goals), the held-out success
    where it was measured, and the throughput."""
    success = record["best_success"]
    marks = "".join("#" if s > 0 else "." for s in success)
    of = f"/{generations}" if generations is not None else ""
    held_out = f"  held-out success {record['held_out_success']:.2f}" if "held_out_success" in record else ""
    return (f"gen {record['generation']:4d}{of}  training success {sum(s > 0 for s in success)}/{len(success)} "
            f"[{marks}] {sum(success) / len(success):.2f}{held_out}  {env_steps_per_s(record):.0f} env steps/s")


PER_TASK_KEYS = ("best_fitness", "median_fitness", "best_success", "success_rate", "offspring_success_rate")


class RunLog:
    """Append-only JSONL writer. Each record is written as one line and fsynced, so the file never holds half a
    record; on resume, :meth:`truncate` drops the records after the checkpoint's generation."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def truncate(self, last_generation: int, then: dict | None = None) -> None:
        """Keep only complete records with ``generation <= last_generation``, and ``then`` after them if given
        (rewritten atomically: a kill leaves the old log or the new one)."""
        keep = [r for r in read_records(self.path) if r["generation"] <= last_generation]
        keep += [then] if then is not None else []
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w") as f:
            for record in keep:
                f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def records(self) -> list[dict]:
        return read_records(self.path)

    def append(self, record: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def read_records(path: str | os.PathLike) -> list[dict]:
    """Every complete record of a run log (an unterminated last line, from a crash mid-write, is ignored)."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines(keepends=True):
        if line.endswith("\n") and line.strip():
            records.append(json.loads(line))
    return records


def per_task_frame(path: str | os.PathLike):
    """The per-task fields of a run log as a long pandas DataFrame: generation, task_index, task, and each field."""
    import pandas as pd

    rows = []
    for r in read_records(path):
        for k, task in enumerate(r["tasks"]):
            row = {"generation": r["generation"], "task_index": k, "task": task,
                   "env_steps_total": r["env_steps_total"]}
            row.update({key: r[key][k] for key in PER_TASK_KEYS if key in r})
            rows.append(row)
    return pd.DataFrame(rows)
