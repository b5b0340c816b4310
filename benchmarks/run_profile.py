"""k) Where a whole run's wall time goes: its phases, and how close it came to keeping every core stepping MuJoCo.

    python -m benchmarks.run_profile demo --json docs/results/bench_run_profile_demo.json            # bringup
    python -m benchmarks.run_profile efficient --json docs/results/bench_run_profile_efficient.json  # the runner
    python -m benchmarks.run_profile --json out.json -- python -m amfea_ros.runner --tasks MT10   # any run command
    python -m benchmarks.run_profile --run-dir runs/latest                                         # a run folder

A named profile (:data:`NAMED`) or any command of the runner or of bringup runs to its end in a folder of its own
(``--output-dir`` is added unless the command gives one): its wall time is the command's, from its start to its
exit. A run folder alone is profiled from what it recorded: from the start of the process that opened it (the
runner, or under bringup the evolver: bringup's own start before it is not seen) to the last file it wrote.

What each phase is, and where it is measured (nothing is estimated; a phase the run's path does not have, the
runner's transport and figures, is ``None``):

- start-up: from the command's start to the run's loop (imports, claim, engine, input ranges, and under bringup the
  nodes starting and discovery), and under bringup the first generation's wait for an evaluator: up to the first
  generation's work out. The loop's start is ``recorded_at - wall_time`` of the first record;
- training, validation and held-out episodes: the phases of each record (``eval_time``, less the evolver's wait for
  an evaluator and its transport; ``validation_time``, ``held_out_time``): while they last the run waits for its
  workers, whose episodes' own clocks give the core-seconds spent stepping (the runner's records; under bringup each
  evaluator's last lines, :data:`amfea_ros.nodes.common.EPISODE_LINE`);
- breeding and tell (``train_time``: ask and tell), a learner's updates (``learner_time``), transport (bringup:
  the evolver's leases out and results in, ``transport_time``), writing (the run folder's lines, best policies and
  checkpoints: the summary's ``write_time``);
- figures (bringup): from the last node's exit (its log's last line) to the last figure written;
- other: what is left (between phases, a run's end: the summary, the evolver's ``linger_s``, the nodes stopping).

The headline is episode core-seconds over wall time × cores.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from amfea_ros.runlog import RunPaths, read_records

from .common import ROOT, machine, write_json
from .report import run_profile as markdown

NAMED = {
    "demo": ("python", "launch_scripts/bringup.py", "--domain-id", "78"),
    "efficient": ("python", "-m", "amfea_ros.runner", "--preset", "efficient"),
}
"""The committed profiles: the demo through bringup (no flag but its own domain) and the laptop budget's best
preset through the runner."""
PHASES = ("start-up", "training episodes", "validation episodes", "held-out episodes", "breeding and tell", "learner",
          "transport", "writing", "figures", "other")
"""The rows of a profile, in the order of a run."""
NODES_AFTER = ("policy_server", "recorder", "arm_sim", "evaluator")
"""The nodes bringup stops once the evolver has exited (their logs' last lines: when they had stopped)."""


@dataclass(frozen=True)
class Span:
    """A run's wall time: from ``started_at`` to ``ended_at`` (seconds since the epoch), and how it was seen."""

    started_at: float
    ended_at: float
    measured: str
    """``command``: the command's start and exit; ``folder``: from what the run folder recorded."""
    cpu_s: float | None = None
    """Every process's CPU seconds (a command's, by the kernel's account of its waited-for children)."""

    @property
    def wall_s(self) -> float:
        return self.ended_at - self.started_at


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(command: list[str], default_out: Path) -> tuple[Path, Span]:
    """Run ``command`` (``python``: this interpreter) from the repository root to its end, in its own
    ``--output-dir`` or else in ``default_out``: the run folder and the span. A failed run is an error."""
    given = output_dir(command)
    argv = [sys.executable if command[0] in ("python", "python3") else command[0], *command[1:]]
    argv += [] if given is not None else ["--output-dir", str(default_out)]
    cpu = children_cpu()
    started = time.time()
    code = subprocess.run(argv, cwd=ROOT).returncode
    ended = time.time()
    if code != 0:
        raise SystemExit(f"error: the run exited with {code}: {shlex.join(command)}")
    return (default_out if given is None else ROOT / given), Span(started, ended, "command", children_cpu() - cpu)


def output_dir(command: list[str]) -> str | None:
    """The ``--output-dir`` a command gives, if any."""
    for arg, after in zip(command, [*command[1:], None]):
        if arg == "--output-dir":
            return after
        if arg.startswith("--output-dir="):
            return arg.split("=", 1)[1]
    return None


def folder_span(out: Path) -> Span:
    """A run folder's span from what it recorded: the start of the process that opened it, to its last file."""
    identity = json.loads(RunPaths(out).config.read_text()).get("identity", {})
    if identity.get("starts", 1) != 1:
        raise SystemExit(f"error: {out} was run in {identity['starts']} starts; a profile is of one start")
    started = (identity.get("started_at") or [None])[-1]
    if started is None:
        raise SystemExit(f"error: {out}/config.json does not say when its run started (a run made before runs "
                         "recorded it): profile the run's command instead")
    newest = max(p.stat().st_mtime for p in out.rglob("*") if p.is_file() and p.name != ".lock")
    return Span(started, newest, "folder")


@dataclass(frozen=True)
class NodeLogs:
    """What the suite's nodes logged under bringup: when each logged its last line, its CPU and episode seconds."""

    last: dict[str, float]
    cpu_s: dict[str, float]
    episode_s: float | None
    """Every evaluator's jobs' seconds, summed (None where an evaluator's log does not say)."""

    @classmethod
    def read(cls, out: Path) -> NodeLogs:
        from amfea_ros.nodes.common import episode_seconds, log_stamps  # under bringup only: rclpy is there

        from .system_throughput import node_cpu

        last, episodes = {}, []
        for log in sorted((out / "logs").glob("*.log")):
            text = log.read_text(errors="replace")
            stamps = log_stamps(text)
            if stamps:
                last[log.stem] = stamps[-1]
            if log.stem.startswith("evaluator"):
                episodes.append(episode_seconds(text))
        episode_s = None if not episodes or None in episodes else sum(episodes)
        return cls(last, node_cpu(out), episode_s)

    def stopped(self) -> float | None:
        """When the last node bringup stops after the evolver had logged its last line."""
        after = [t for name, t in self.last.items() if name.startswith(NODES_AFTER)]
        return max(after) if after else None


def _sum(records: list[dict], key: str) -> float:
    return float(sum(r.get(key, 0.0) for r in records))


def _newest(paths) -> float | None:
    """When the newest of ``paths`` that exist was written (None: none exists)."""
    times = [p.stat().st_mtime for p in paths if p.is_file()]
    return max(times) if times else None


@dataclass(frozen=True)
class RunFolder:
    """What a run folder says of its run's time: its records, summary and settings, and its nodes' logs (bringup)."""

    paths: RunPaths
    records: list[dict]
    summary: dict
    config: dict
    nodes: NodeLogs | None
    """None for a runner's folder (no node logs)."""

    @classmethod
    def read(cls, out: Path) -> RunFolder:
        paths = RunPaths(out)
        records = read_records(paths.log)
        if not records or "recorded_at" not in records[0]:
            raise SystemExit(f"error: {paths.log} holds no timed record (recorded_at): nothing to profile")
        summary = json.loads(paths.summary.read_text()) if paths.summary.exists() else {}
        nodes = NodeLogs.read(out) if (out / "logs" / "evolver.log").exists() else None
        return cls(paths, records, summary, json.loads(paths.config.read_text()), nodes)

    @property
    def loop_started(self) -> float:
        """When the run's loop started (its first record's time, less the loop's time to it)."""
        return self.records[0]["recorded_at"] - self.records[0]["wall_time"]

    def wall(self, span: Span) -> dict[str, float | None]:
        """Each phase's wall seconds (None: the run's path has no such phase); other is what they leave of the span."""
        records, bringup = self.records, self.nodes is not None
        first_wait = records[0].get("evaluator_wait_time", 0.0)  # start-up; a later wait for an evaluator is other
        transport = _sum(records, "transport_time")
        phases = {
            "start-up": self.loop_started - span.started_at + first_wait,
            "training episodes": _sum(records, "eval_time") - _sum(records, "evaluator_wait_time") - transport,
            "validation episodes": _sum(records, "validation_time"),
            "held-out episodes": _sum(records, "held_out_time"),
            "breeding and tell": _sum(records, "train_time"),
            "learner": _sum(records, "learner_time"),
            "transport": transport if bringup else None,
            "writing": self.summary.get("write_time", _sum(records, "write_time")),
            "figures": self.figures() if bringup else None,
        }
        phases["other"] = span.wall_s - sum(v for v in phases.values() if v is not None)
        return phases

    def figures(self) -> float:
        """Bringup's figures: from the last node's exit to the last figure written (0: none was)."""
        start = self.nodes.stopped() or self.nodes.last.get("evolver")
        drawn = _newest(self.paths.figures.glob("*.png"))
        return 0.0 if drawn is None or start is None else max(0.0, drawn - start)

    def episode_core_s(self) -> dict[str, float | None]:
        """The episodes' core-seconds by phase, and in all (None where an evaluator's log does not say)."""
        held_out = _sum(self.records, "held_out_episode_time")
        validation = _sum(self.records, "validation_episode_time")
        if self.nodes is not None:  # the evaluators' own totals
            total = self.nodes.episode_s
            training = None if total is None else total - held_out - validation
        else:
            training = _sum(self.records, "episode_time")
            total = training + held_out + validation
        return {"training episodes": training, "validation episodes": validation, "held-out episodes": held_out,
                "total": total}

    def marks(self) -> dict[str, float | None]:
        """When each step of the run came (seconds since the epoch)."""
        marks = {"loop started": self.loop_started, "last record": self.records[-1]["recorded_at"],
                 "summary written": _newest([self.paths.summary])}
        if self.nodes is not None:
            marks.update({"evolver exited": self.nodes.last.get("evolver"), "nodes stopped": self.nodes.stopped(),
                          "figures written": _newest(self.paths.figures.glob("*"))})
        return marks

    def settings(self) -> dict:
        """The settings that say what the run was."""
        run, algorithm, evaluation = self.config["run"], self.config["algorithm"], self.config["evaluation"]
        return {"tasks": run["tasks"], "preset": run.get("preset"), "search": algorithm.get("search"),
                "pop_per_task": algorithm["pop_per_task"], "generations": algorithm["generations"],
                "steps": evaluation["steps"], "episodes": evaluation["episodes"],
                "held_out_episodes": evaluation["held_out_episodes"], "workers": self.config["evaluator"]["workers"],
                "complete": self.summary.get("complete")}


def profile(out: Path, span: Span, cores: int) -> dict:
    """The phases of the run in ``out`` over ``span``, in wall seconds, and its episodes' core-seconds."""
    folder = RunFolder.read(out)
    wall, core_s = folder.wall(span), folder.episode_core_s()
    total = core_s.pop("total")
    return {
        "path": "runner" if folder.nodes is None else "bringup",
        "measured": span.measured,
        "wall_s": span.wall_s,
        "cores": cores,
        "phases": [{"phase": name, "wall_s": wall[name], "episode_core_s": core_s.get(name)} for name in PHASES],
        "episode_core_s": total,
        "stepping_share": None if total is None else total / (span.wall_s * cores),
        "marks_s": {name: None if t is None else t - span.started_at
                    for name, t in {**folder.marks(), "end": span.ended_at}.items()},
        "cpu_s": span.cpu_s,
        "node_cpu_s": None if folder.nodes is None else folder.nodes.cpu_s,
        "run": folder.settings(),
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[argv.index("--") + 1:] if "--" in argv else []
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", nargs="?", help=f"a named profile ({', '.join(NAMED)}), or the label of the command after "
                                           "--")
    p.add_argument("--run-dir", default="", help="profile this run folder from what it recorded instead")
    p.add_argument("--json", default="", help="also write the profile to this JSON file")
    a = p.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    if sum(bool(x) for x in (command, a.run_dir, a.name in NAMED)) != 1:
        p.error(f"give one of: a named profile ({', '.join(NAMED)}), a command after --, or --run-dir")
    command = command or list(NAMED.get(a.name, ()))
    with tempfile.TemporaryDirectory(prefix="amfea_profile_") as tmp:
        if a.run_dir:
            out = Path(a.run_dir).resolve()
            span = folder_span(out)
        else:
            out, span = run(command, Path(tmp) / "run")
        result = profile(out, span, os.cpu_count() or 1)
    result = {"name": a.name or "", "command": shlex.join(command) if command else None, **result}
    print()
    print(markdown({"machine": machine(), "loadavg": os.getloadavg(), **result}))  # the table docs/performance.md shows
    write_json(a.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
