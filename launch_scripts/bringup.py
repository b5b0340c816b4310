#!/usr/bin/env python3
"""Start the amfea_ros suite as separate processes: evolver, N evaluators, policy server, optional simulated arm.

    python launch_scripts/bringup.py                      # short MT10 demo (minutes on 2 cores)
    python launch_scripts/bringup.py --tasks MT10 --pop-per-task 60 --generations 200 --evaluators 8
    python launch_scripts/bringup.py --arm reach-v3       # also drive a simulated arm with the best reach policy

Every flag of the run is a setting of amfea_ros/settings.py (the same names as the runner's flags and the evolver's
ROS parameters). The graph runs on your ROS_DOMAIN_ID (42 when it is unset, or --domain-id) with LOCALHOST discovery
unless --discovery says otherwise; bringup prints the line to export in another shell to watch it or to add
evaluators:

    export ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    python -m amfea_ros.nodes.evaluator

A second run on the same domain needs its own --namespace (its topics are then /<namespace>/amfea/...); without one
its evolver refuses to start. bringup watches every process it started: an evaluator that dies is reported with the
end of its log, and when none is left the run stops with an error.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from amfea_ros.orchestration import auth
from amfea_ros.orchestration import suite as described
from amfea_ros.orchestration.locks import Locked, child_environment, namespace_lock
from amfea_ros.orchestration.policyfile import PolicyFileError, load_policies
from amfea_ros.orchestration.processes import (
    DISCOVERY_SERVER_READY,
    SERVER_LEASE_S,
    Children,
    discovery_server_command,
    ros_environment,
    suite_evaluators,
)
from amfea_ros.orchestration.rundir import (
    READY,
    RunDirError,
    checkpoint_generation,
    claim,
    discard_new_folder,
    peek_identity,
    write_json,
)
from amfea_ros.runlog import RunPaths, progress_line, read_records
from amfea_ros.settings import (
    NODE_SETTINGS,
    PACKAGE_YAML,
    RUN_SECTIONS,
    add_arguments,
    parse,
    yaml_value,
)
from amfea_ros.tools import build_interfaces
from amfea_ros.transport.messages import BUILD_HINT, available
from amfea_ros.transport.names import DEFAULT_DOMAIN_ID, task_slug
from amfea_ros.video import VIDEOS_HELP


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    # The defaults are a short demo: MT10, 10 individuals per task, 60 generations of 150-step episodes (~5 min).
    add_arguments(p, (*RUN_SECTIONS, "transport"), ("fast_env", "workers"))
    add = p.add_argument_group("suite (the processes, the graph, what is shown)").add_argument
    add("--evaluators", type=int, default=None,
        help="evaluator processes, each evaluating in its own process unless --workers is given (default: one "
             "evaluator, one DDS participant, on a worker process per core)")
    add("--arm", metavar="TASK", default=None, help="start a simulated arm on TASK driven by the policy "
                   "(a task of the run: its name, topic slug or index; a twin by its index)")
    add("--serve", metavar="RUN_DIR", default=None, help="serve a finished run (its folder, best/ or one "
                   ".npz): the policy server (and --arm) without evolver or evaluators, until Ctrl-C")
    add("--arm-steps", type=int, default=None, help="steps per arm episode (default: the run's --steps; "
                   "with --serve 500, Metaworld's evaluation length); episodes end at success")
    add("--no-policy-server", action="store_true")
    add("--no-bag", action="store_true", help="do not record the run's topics into <run>/bag (a ROS 2 "
                   "bag in MCAP: generation stats, RMP, tasks, best policies, arm episodes, diagnostics)")
    add("--domain-id", type=int, default=None,
                   help=f"ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID, or {DEFAULT_DOMAIN_ID} when it is "
                        "unset)")
    add("--namespace", default="", help="ROS namespace of every node, e.g. /run2: a second run on the "
                                                   "same domain (topics /run2/amfea/...)")
    add("--discovery", default="LOCALHOST", choices=["LOCALHOST", "SUBNET", "SYSTEM_DEFAULT", "OFF"],
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE (SUBNET lets evaluators on other hosts join)")
    add("--discovery-server", metavar="HOST:PORT", default=None,
                   help="start Fast DDS's discovery server on HOST:PORT (a second after ';' is a redundant one) and "
                        "run every process as its client: discovery without multicast; other hosts join with "
                        "ROS_DISCOVERY_SERVER=HOST:PORT (docs/cluster.md)")
    add("--shm", action="store_true",
                   help="use the package's large shared-memory Fast DDS profile (transport/fastdds_shm.xml)")
    add("--quiet", action="store_true", help="no per-generation progress lines")
    add("--videos", action="store_true", help=VIDEOS_HELP)
    return parse(p, argv)


def discovery_exports(servers: str | None, *, cli: bool = False) -> str:
    """The variables that make a process a client of the run's discovery server(s) (the ros2 CLI as a super
    client, which sees the whole graph); empty without one."""
    if not servers:
        return ""
    return f" ROS_DISCOVERY_SERVER='{servers}'" + (" ROS_SUPER_CLIENT=TRUE" if cli else "")


def start_discovery_servers(suite: Children, servers: str | None, timeout_s: float = 20.0) -> str | None:
    """Fast DDS's discovery server on each address of ``servers`` (``;``-separated: server i is the i-th, as
    ``ROS_DISCOVERY_SERVER`` numbers them), each waited for until it listens; what went wrong, or None."""
    for i, address in enumerate(servers.split(";") if servers else []):
        name = f"discovery_server_{i}"
        try:
            cmd, extra = discovery_server_command(address, i)  # (ValueError naming a malformed address)
        except (ValueError, FileNotFoundError) as exc:
            return f"--discovery-server: {exc}"
        proc = suite.start(name, cmd, env={**suite.env, **extra})
        deadline = time.monotonic() + timeout_s
        while DISCOVERY_SERVER_READY not in suite.log(name):
            if proc.poll() is not None or time.monotonic() > deadline:
                return (f"the discovery server on {address} did not start (is the port taken?):\n"
                        f"{tail(suite.log(name), 5)}")
            time.sleep(0.1)
    return None


def node_cmd(module: str, params: dict, namespace: str = "", *, params_file: bool = True) -> list[str]:
    """A node's command line: the package's parameter file (unless ``params_file`` is false: the evolver gets only
    the settings given, so that it can tell them from defaults on a resume), then ``params``."""
    cmd = [sys.executable, "-m", f"amfea_ros.nodes.{module}", "--ros-args"]
    if params_file:
        cmd += ["--params-file", PACKAGE_YAML]
    if namespace:
        cmd += ["-r", f"__ns:={namespace}"]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={yaml_value(value)}"]
    return cmd


class Progress:
    """bringup's progress lines from the run log, one per generation as it appears. The ETA is estimated from the
    generations after the initial one (generation 0 also carries the start-up and the first held-out evaluation)."""

    def __init__(self, log_path: Path, generations: int, started: float) -> None:
        self.log_path, self.generations, self.shown, self.started = log_path, generations, 0, started
        self.first_seen: float | None = None  # when generation 0's record was first read

    def eta_s(self, generation: int, now: float) -> float | None:
        if self.first_seen is None or generation < 1:
            return None
        return (now - self.first_seen) / generation * max(0, self.generations - generation)

    def show(self) -> None:
        records = read_records(self.log_path)
        for r in records[self.shown:]:
            now = time.monotonic()
            if r["generation"] == 0 and self.first_seen is None:
                self.first_seen = now
            eta = self.eta_s(r["generation"], now)
            print(f"[{now - self.started:7.1f}s] " + ("ETA   ...     " if eta is None else f"ETA {eta / 60:5.1f} min  ")
                  + progress_line(r, self.generations), flush=True)
        self.shown = len(records)


def tail(text: str, lines: int = 15) -> str:
    return "\n".join("    " + line for line in text.rstrip().splitlines()[-lines:])


def watch(suite: Children, evaluators: list[str], reported: set[str], restarts: dict | None = None) -> str | None:
    """Report each evaluator that exited (once, with its log's tail); an error text when none is left or another
    helper (policy server, arm) died. A discovery server that exits is reported and the run goes on: the processes
    that have matched keep their connections (docs/cluster.md); it is started again on its address once the lease it
    announced has run out (``restarts``: name -> when), so that processes starting later find the run again. A
    recorder that exits is reported and the run goes on without its bag."""
    restarts = {} if restarts is None else restarts
    for name, due in list(restarts.items()):
        if time.monotonic() >= due:
            del restarts[name]
            reported.discard(name)
            suite.restart(name)
            print(f"{name}: started again", file=sys.stderr, flush=True)
    for name, proc in list(suite.procs.items()):
        if name == "evolver" or name in reported or proc.poll() is None:
            continue
        reported.add(name)
        print(f"warning: {name} exited with code {proc.returncode}; the end of {suite.log_dir / (name + '.log')}:\n"
              f"{tail(suite.log(name))}", file=sys.stderr, flush=True)
        if name.startswith("discovery_server_"):
            restarts[name] = time.monotonic() + SERVER_LEASE_S + 1.0
        elif name not in evaluators and name != "recorder":
            return f"{name} exited with code {proc.returncode}"
    if evaluators and all(e in reported for e in evaluators):
        return f"all {len(evaluators)} evaluators exited; nothing is left to evaluate the run"
    return None


def graph_domain(flag: int | None, env=os.environ) -> int:
    """The graph's ROS_DOMAIN_ID: the flag, else the shell's ROS_DOMAIN_ID, else DEFAULT_DOMAIN_ID."""
    return flag if flag is not None else int(env.get("ROS_DOMAIN_ID") or DEFAULT_DOMAIN_ID)


def wait_for_evolver(suite: Children, interrupted: list, timeout_s: float = 120.0) -> str | None:
    """Until the evolver says it is ready; an error text when it exits first (e.g. another run holds the
    namespace) or is not ready within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    evolver = suite.procs["evolver"]
    while time.monotonic() < deadline and not interrupted:
        if READY in suite.log("evolver"):
            return None
        if evolver.poll() is not None:
            return f"the evolver exited with code {evolver.returncode}:\n{tail(suite.log('evolver'))}"
        time.sleep(0.1)
    return None if interrupted else f"the evolver was not ready within {timeout_s:.0f} s"


def hold_namespace(domain: int, namespace: str, role: str, why: str):
    """This host's lock of (domain, namespace), or None after printing the one-line refusal (``why``: what to do)."""
    try:
        return namespace_lock(domain, namespace).acquire(role=role)
    except Locked as exc:
        print(f"error: {exc}: {why}", file=sys.stderr, flush=True)
        return None


def open_suite(domain: int, a, log_dir: Path, ros_log: Path):
    """The suite's process group on its graph, its discovery servers started, and SIGINT/SIGTERM noted in the list
    returned beside it (the loops stop on them); an exit code instead when a discovery server did not start."""
    env = ros_environment(domain, a.discovery, ros_log, shm=a.shm, discovery_server=a.discovery_server)
    suite = Children(env, log_dir)
    if (problem := start_discovery_servers(suite, a.discovery_server)) is not None:
        print(f"error: {problem}", file=sys.stderr, flush=True)
        suite.stop()
        return 1
    interrupted = []
    signal.signal(signal.SIGINT, lambda *_: interrupted.append(signal.SIGINT))
    signal.signal(signal.SIGTERM, lambda *_: interrupted.append(signal.SIGTERM))
    return suite, interrupted


def start(suite: Children, spec: described.NodeSpec, namespace: str, **kw):
    """One node of the suite description as a child process."""
    return suite.start(spec.name, node_cmd(spec.module, spec.parameters, namespace, params_file=spec.params_file),
                       **kw)


def serve(settings, a, domain: int) -> int:
    """``--serve RUN_DIR``: the policy server on a finished run's policies (and the arm), until Ctrl-C."""
    try:
        served = load_policies(a.serve)
        steps = a.arm_steps or described.SERVE_STEPS
        arm = described.arm_parameters(served.tasks, a.arm, settings.run.seed, steps) if a.arm else None
    except (PolicyFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    ns_lock = hold_namespace(domain, a.namespace, "policy_server", "an evolver is live there (two writers on the "
                             "best-policy topics); serve in another namespace (--namespace /served) or stop that run")
    if ns_lock is None:
        return 2
    work = Path(tempfile.mkdtemp(prefix="amfea_serve_"))
    opened = open_suite(domain, a, work / "logs", work / "ros_log")
    if isinstance(opened, int):
        return opened
    suite, interrupted = opened
    server_spec, *others = described.served_suite(str(Path(a.serve).resolve()), arm)
    server_env, fds = child_environment([ns_lock], suite.env)
    server = start(suite, server_spec, a.namespace, env=server_env, pass_fds=fds)
    deadline = time.monotonic() + 60
    while "serving" not in suite.log("policy_server") and server.poll() is None and time.monotonic() < deadline \
            and not interrupted:
        time.sleep(0.1)
    if server.poll() is not None:
        suite.stop()
        print(f"error: the policy server refused to serve:\n{tail(suite.log('policy_server'), 3)}",
              file=sys.stderr, flush=True)
        return 2 if server.returncode == 2 else 1
    for spec in others:
        start(suite, spec, a.namespace)
    print_serving(served, a, domain, arm, work / "logs")
    problem = None
    while not interrupted and problem is None:
        for name, proc in suite.procs.items():
            if proc.poll() is not None:
                problem = f"{name} exited with code {proc.returncode}:\n{tail(suite.log(name))}"
        time.sleep(0.2)
    codes = suite.stop()
    if problem is not None:
        print(f"error: {problem}; stopped every process (exit codes {codes})", file=sys.stderr, flush=True)
        return 1
    print(f"interrupted by {signal.Signals(interrupted[0]).name}; stopped {len(codes)} processes (exit codes "
          f"{codes})", flush=True)
    return 128 + int(interrupted[0])


def print_serving(served, a, domain: int, arm: dict | None, log_dir: Path) -> None:
    """What a served run answers, and what to type in another shell."""
    ns = a.namespace
    slugs = [task_slug(t, k, served.tasks.count(t) > 1) for k, t in enumerate(served.tasks)]
    served_slugs = [slugs[p.index] for p in served.policies]
    print(f"serving {len(served.policies)} policies of {a.serve} on ROS_DOMAIN_ID={domain} ({a.discovery})"
          f"{' in namespace ' + ns if ns else ''}; logs in {log_dir}\n"
          f"from another shell:\n  export ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE={a.discovery}"
          f"{discovery_exports(a.discovery_server, cli=True)}\n"
          f"  ros2 topic echo {ns}/amfea/best_policy/{served_slugs[0]}\n"
          f"  ros2 service call {ns}/amfea/get_action amfea_msgs/srv/GetAction "
          f"\"{{task: '{served_slugs[0]}', observation: [{', '.join(['0.0'] * 39)}]}}\"", flush=True)
    if arm is not None:
        print(f"the arm runs {arm['task']} ({arm['steps']}-step episodes, ending at success); command a goal:\n"
              f"  ros2 action send_goal {ns}/amfea/arm/run_episode amfea_msgs/action/RunEpisode "
              f"\"{{target: {{header: {{frame_id: ''}}}}}}\" --feedback      # a goal drawn from the goal space\n"
              f"  ros2 topic pub --once {ns}/amfea/arm/goal geometry_msgs/msg/PointStamped "
              f"'{{header: {{frame_id: world}}, point: {{x: 0.05, y: 0.85, z: 0.2}}}}'", flush=True)


def claim_run(settings, a, domain: int):
    """Before anything is written: this host's lock of the namespace, then the run folder (a new one by default;
    one that holds a run only with --resume or --overwrite; never one another process runs in). Returns the
    settings as the folder decided, the two locks and the folder's earlier identity (on a resume), or an exit
    code after printing why not."""
    ns_lock = hold_namespace(domain, a.namespace, "bringup", "another run owns it; give this one its own "
                             "--namespace (e.g. /run2) or --domain-id")
    if ns_lock is None:
        return 2
    try:
        settings, folder_lock = claim(settings, a.given)
    except RunDirError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    previous = peek_identity(Path(settings.run.output_dir)) if settings.run.resume else None
    return settings, ns_lock, folder_lock, previous


def log_folder(out: Path, previous: dict | None) -> Path:
    """The run folder's logs/ for this start: the logs of an earlier start stay beside it as logs.start<n>."""
    log_dir = out / "logs"
    if previous is not None and log_dir.exists():
        log_dir.rename(out / f"logs.start{previous['starts']}")
    log_dir.mkdir(exist_ok=True)
    return log_dir


def main(argv=None) -> int:
    settings, a = parse_args(argv)
    domain = graph_domain(a.domain_id)
    if a.serve:
        return serve(settings, a, domain)
    steps = a.arm_steps or settings.evaluation.steps
    try:
        arm = described.arm_parameters(settings.run.task_list, a.arm, settings.run.seed, steps) if a.arm else None
    except ValueError as exc:
        print(f"error: --arm: {exc}", file=sys.stderr, flush=True)
        return 2
    new_folder = not settings.run.output_dir
    claimed = claim_run(settings, a, domain)
    if isinstance(claimed, int):
        return claimed
    settings, ns_lock, folder_lock, previous = claimed
    out = Path(settings.run.output_dir)
    log_dir = log_folder(out, previous)
    if not available():
        print(f"amfea_msgs is not built in this environment; building it now ({BUILD_HINT}) ...", flush=True)
        build_interfaces.build()
    opened = open_suite(domain, a, log_dir, out / "ros_log")
    if isinstance(opened, int):
        return opened
    suite, interrupted = opened
    started = time.monotonic()
    print(f"run folder: {out}" + (f" (resumed: start {previous['starts'] + 1})" if previous else ""), flush=True)
    # The evolver gets only the settings given here (a resumed run takes the others from its config.json).
    given = {name: value for name, value in settings.flat().items()
             if name in NODE_SETTINGS["evolver"] and (name in a.given or name in ("output_dir", "resume", "preset"))}
    # The run key (its membership): the shell's AMFEA_KEY_FILE, else the run folder's run.key (kept on resume).
    key_file = str(auth.run_key_file("", out))
    a.evaluators, workers = suite_evaluators(a.evaluators,
                                             settings.evaluator.workers if "workers" in a.given else None)
    evolver_spec, *others = described.run_suite(
        given, key_file, str(out), evaluators=a.evaluators, workers=workers, fast_env=settings.evaluator.fast_env,
        tag=described.evaluator_tag(), policy_server=not a.no_policy_server, bag=not a.no_bag, arm=arm)
    # The evolver first, holding the locks taken above: it claims the namespace across hosts, before any evaluator
    # joins.
    evolver_env, fds = child_environment([ns_lock, folder_lock], suite.env)
    evolver = start(suite, evolver_spec, a.namespace, env=evolver_env, pass_fds=fds)
    problem = wait_for_evolver(suite, interrupted)
    evaluators = [spec.name for spec in others if spec.module == "evaluator"]
    if problem is None:
        for spec in others:
            start(suite, spec, a.namespace)
        write_json(RunPaths(out).pids, {"bringup": os.getpid(), **{n: p.pid for n, p in suite.procs.items()}})
        print_watching(a, domain, workers, key_file, log_dir)
    elif evolver.poll() == 2:  # refused (another evolver owns the namespace, settings disagree): nothing written
        suite.stop()
        print(f"error: the evolver refused to start:\n{tail(suite.log('evolver'), 3)}", file=sys.stderr, flush=True)
        if new_folder:
            discard_new_folder(out)
        return 2
    problem = follow(suite, evaluators, problem, interrupted, a.quiet,
                     Progress(RunPaths(out).log, settings.algorithm.generations, started))
    return finish(suite, out, problem, interrupted, a.videos, started)


def print_watching(a, domain: int, workers: int, key_file: str, log_dir: Path) -> None:
    """What runs, where, and what to type in another shell to watch it or to add an evaluator."""
    ns = a.namespace
    each = "in process" if workers == 0 else f"{os.cpu_count() if workers == -1 else workers} workers"
    print(f"amfea_ros: evolver + {a.evaluators} evaluator{'s' if a.evaluators > 1 else ''} ({each}"
          f"{' each' if a.evaluators > 1 else ''}){' + policy server' if not a.no_policy_server else ''}"
          f"{' + arm on ' + a.arm if a.arm else ''} on ROS_DOMAIN_ID={domain} ({a.discovery})"
          f"{' in namespace ' + ns if ns else ''}; logs in {log_dir}\n"
          f"watch it from another shell:\n  export ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{a.discovery}{discovery_exports(a.discovery_server, cli=True)}\n"
          f"  ros2 topic echo {ns}/amfea/generation_stats\n"
          f"add an evaluator (the key file is the membership of the run; copy it to other hosts):\n"
          f"  {discovery_exports(a.discovery_server).strip()}{' ' if a.discovery_server else ''}"
          f"AMFEA_KEY_FILE={key_file} python -m amfea_ros.nodes.evaluator"
          f"{' --ros-args -r __ns:=' + ns if ns else ''}", flush=True)
    if a.arm:
        print(f"command the arm's goal (frame world, metres; within the task's goal space) from that shell:\n"
              f"  ros2 topic pub --once --qos-durability transient_local --qos-reliability reliable "
              f"{ns}/amfea/arm/goal geometry_msgs/msg/PointStamped "
              f"'{{header: {{frame_id: world}}, point: {{x: 0.05, y: 0.85, z: 0.2}}}}'", flush=True)


def follow(suite: Children, evaluators: list[str], problem: str | None, interrupted: list, quiet: bool,
           progress: Progress) -> str | None:
    """Progress lines while the evolver runs and every helper lives; what went wrong, if anything."""
    reported, restarts = set(), {}
    evolver = suite.procs["evolver"]
    while problem is None and evolver.poll() is None and not interrupted:
        if not quiet:
            progress.show()
        problem = watch(suite, evaluators, reported, restarts)
        time.sleep(0.5)
    if not quiet and problem is None:
        progress.show()
    return problem


def finish(suite: Children, out: Path, problem: str | None, interrupted: list, videos: bool,
           started: float) -> int:
    """Every process stopped, then the exit code and what the run left: its summary, figures and videos."""
    stop_started = time.monotonic()
    codes = suite.stop()
    kept = where_it_stands(out)
    if problem is not None:
        print(f"error: {problem}; stopped every process (exit codes {codes}); {kept}", file=sys.stderr, flush=True)
        return 1
    if interrupted:
        print(f"interrupted by {signal.Signals(interrupted[0]).name}; stopped {len(codes)} processes in "
              f"{time.monotonic() - stop_started:.1f} s (exit codes {codes}); {kept}", flush=True)
        return 128 + int(interrupted[0])  # 130 for SIGINT (Ctrl-C), 143 for SIGTERM
    code = codes["evolver"]
    summary_path = RunPaths(out).summary
    if code != 0 or not summary_path.exists():
        print(f"the evolver failed (exit {code}); the end of {suite.log_dir / 'evolver.log'}:\n"
              f"{tail(suite.log('evolver'))}", file=sys.stderr)
        return code or 1
    print_summary(json.loads(summary_path.read_text()), time.monotonic() - started)
    try:
        from amfea_ros.figures import render

        figures = render(out)
        print(f"figures: {', '.join(str(f) for f in figures)}")
    except ImportError:
        print("figures: matplotlib is not installed (pip install -e '.[analysis]'), none written")
    if videos:
        from amfea_ros.video import film_run

        print(film_run(out), flush=True)
    print(f"results: {out} (run_log.jsonl, checkpoint, best/, summary.json, figures/, logs/"
          + (", videos/)" if videos else ")"))
    return 0


def print_summary(summary: dict, seconds: float) -> None:
    held = summary.get("held_out_success_per_task") or [None] * len(summary["tasks"])
    print(f"\nsummary: training success (training goals) and held-out success (Metaworld's own evaluation, "
          f"{summary.get('held_out_episodes', 0)} episodes per task on goals training never used)")
    for task, fit, suc, ho in zip(summary["tasks"], summary["best_fitness"], summary["best_success"], held):
        print(f"  {task:32s} best fitness {fit:9.1f}  training {suc:.2f}  held-out "
              f"{'—' if ho is None else f'{ho:.2f}'}")
    held_out = summary.get("held_out_success")
    print(f"  training success {summary['training_success']:.2f}, held-out success "
          f"{'—' if held_out is None else f'{held_out:.2f}'} after {summary['generations']} generations, "
          f"{summary['env_steps_total']} env steps, {seconds:.0f} s")


def where_it_stands(out: Path) -> str:
    """What a stopped run left, as the checkpoint on disk says (never a checkpoint that was not written)."""
    try:
        generation = checkpoint_generation(out)
    except (OSError, ValueError, KeyError):
        return f"checkpoint in {out}"
    if generation is None:
        return f"no checkpoint was written in {out}"
    return f"checkpoint at generation {generation} in {out}; continue with --resume --output-dir {out}"


if __name__ == "__main__":
    raise SystemExit(main())
