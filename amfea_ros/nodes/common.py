"""What every node process shares: rclpy start-up with our own signal handling, a clean spin loop, isolation
defaults, and the health counters published on ``/diagnostics``.

rclpy's default SIGINT handler can miss a signal while blocked in rcl_wait (seen with processes started in the
background). Nodes here install their own SIGINT/SIGTERM handlers that only set a flag, and spin in short slices
(:func:`spin_ready`: what is ready, then the node's own step), so a stop request is seen within one slice.

Isolation: a node started without ``ROS_DOMAIN_ID`` / ``ROS_AUTOMATIC_DISCOVERY_RANGE`` joins domain 42 with
localhost-only discovery (what bringup uses), never the wide-open defaults (domain 0, whole subnet). Set both
variables to reach other hosts (docs/ros_api.md, "Isolation and several hosts").
"""

from __future__ import annotations

import os
import re
import resource
import signal
import socket
import string
import sys
import threading
import time
import traceback
from collections.abc import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..settings import NODE_SETTINGS, SPECS, Settings
from ..transport.heap import retain_freed_memory
from ..transport.names import DEFAULT_DISCOVERY, DEFAULT_DOMAIN_ID
from ..transport.profiles import DEFAULT_PROFILE


def isolation_defaults(env=os.environ) -> tuple[str, str]:
    """Fill in the suite's domain and discovery range (and its Fast DDS profile) where the environment leaves them
    unset; returns domain and range."""
    env.setdefault("ROS_DOMAIN_ID", str(DEFAULT_DOMAIN_ID))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", DEFAULT_DISCOVERY)
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(DEFAULT_PROFILE))
    return env["ROS_DOMAIN_ID"], env["ROS_AUTOMATIC_DISCOVERY_RANGE"]


_PARAMETER_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                    float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def descriptor(name: str) -> ParameterDescriptor:
    """A setting's ROS parameter descriptor: description, type, range, choices, read-only."""
    spec = SPECS[name]
    d = ParameterDescriptor(name=name, type=_PARAMETER_TYPES[spec.type], description=spec.help,
                            read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(map(str, spec.choices))
    if spec.low is not None or spec.high is not None:
        if spec.type is int:
            d.integer_range = [IntegerRange(from_value=int(-(2**63) if spec.low is None else spec.low),
                                            to_value=int(2**63 - 1 if spec.high is None else spec.high), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(
                from_value=-sys.float_info.max if spec.low is None else float(spec.low),
                to_value=sys.float_info.max if spec.high is None else float(spec.high), step=0.0)]
    return d


def declare_settings(node, role: str, on_change=None) -> Settings:
    """Declare the settings of a node of ``role`` (:data:`amfea_ros.settings.NODE_SETTINGS`) as parameters with
    descriptors and return the tree they give. Raises ValueError, naming the parameter, for a value of the wrong type
    or out of range. ``on_change(settings)`` is called when a parameter that is not read-only is set at run time; a
    value the tree refuses is refused with its reason."""
    names = NODE_SETTINGS[role]
    values = {}
    for name in names:
        try:
            values[name] = node.declare_parameter(name, SPECS[name].default, descriptor(name)).value
        except Exception as exc:  # rclpy's InvalidParameterTypeException / InvalidParameterValueException
            raise ValueError(f"parameter {name}: {exc}") from exc
    settings = Settings.from_flat(values)
    node.idle_wait_s = settings.transport.idle_wait_s
    state = {"settings": settings}

    def on_set(params) -> SetParametersResult:
        try:
            updated = state["settings"].updated(**{p.name: p.value for p in params if p.name in SPECS})
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        state["settings"] = updated
        if on_change is not None:
            on_change(updated)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return settings


class Health:
    """A node's counters (accepted work, rejected input by reason, faults, ...), published every ``period_s`` on
    ``/diagnostics`` as one ``diagnostic_msgs/DiagnosticStatus`` named ``amfea/<name>``. Rejections are logged with
    their reason; a flood of one reason is logged for the first 10 and then every 100th."""

    def __init__(self, node, name: str, period_s: float = 1.0) -> None:
        from ..transport import qos

        self.node, self.name = node, name
        self.counts: dict[str, int] = {}
        self.info: dict[str, object] = {}
        self._reported_rejections = 0
        self.warning: str | None = None
        """A standing condition (e.g. no evaluator): the status stays WARN with this message while it is set."""
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", qos.STATUS)
        node.create_timer(period_s, self.publish)

    def count(self, key: str, n: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + n

    def faulted(self, errors, where: str) -> None:
        """Count the faults among a batch's per-individual ``errors`` (empty: none) and log the first, once."""
        faults = sum(1 for e in errors if e)
        if faults:
            self.count("faults", faults)
            self.node.get_logger().warning(f"{where}: {faults} individuals faulted "
                                           f"({next(e for e in errors if e)[:200]}); they keep the fault fitness")

    def tally(self, key: str) -> int | None:
        """Count one more ``key``; its count where this one is to be logged (the first 10, then every 100th: a
        flood of one kind stays readable), else None."""
        self.count(key)
        n = self.counts[key]
        return n if n <= 10 or n % 100 == 0 else None

    def reject(self, reason: str, text: str) -> None:
        if (n := self.tally(f"rejected.{reason}")) is not None:
            self.node.get_logger().warning(f"rejected ({reason}, #{n}): {text}")

    @property
    def rejected(self) -> dict[str, int]:
        return {k.split(".", 1)[1]: v for k, v in self.counts.items() if k.startswith("rejected.")}

    def publish(self) -> None:
        total = sum(self.rejected.values())
        status = DiagnosticStatus()
        status.name, status.hardware_id = f"amfea/{self.name}", socket.gethostname()
        fresh = total - self._reported_rejections
        self._reported_rejections = total
        status.level = DiagnosticStatus.WARN if fresh or self.warning else DiagnosticStatus.OK
        status.message = "; ".join(m for m in (self.warning, f"{fresh} inputs rejected in the last period"
                                                                  if fresh else None) if m) or "ok"
        values = {"pid": os.getpid(), **self.info, **self.counts, "rejected.total": total}
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status]
        self.pub.publish(msg)


class Interrupted(BaseException):
    """Raised from inside a long evaluation when a stop was requested (a BaseException, so that no fault handler
    takes it for an episode fault)."""


class Stopper:
    """SIGINT/SIGTERM set a flag; :data:`STOP` is the running process's one."""

    def __init__(self) -> None:
        self.requested = False
        self.signum = 0
        signal.signal(signal.SIGINT, self._handle)
        signal.signal(signal.SIGTERM, self._handle)

    def _handle(self, signum, frame) -> None:
        self.requested = True
        self.signum = signum

    def check(self) -> None:
        """Raise :class:`Interrupted` when a stop was requested."""
        if self.requested:
            raise Interrupted


STOP: Stopper | None = None


class SuiteNode(Node):
    """A node of the suite: what :func:`run_node` relies on, with the defaults a node keeps unless it says more."""

    finished: bool = False
    """True ends the spin loop; the process then exits with :attr:`exit_code`."""
    exit_code: int = 0
    stop_reason: str | None = None
    """Why the node stopped, when it stopped on a fault (set by :func:`run_node`; :meth:`close` may record it)."""
    idle_wait_s: float = SPECS["idle_wait_s"].default
    """How long the loop waits for events while the node is not busy (its ``idle_wait_s`` parameter)."""

    @property
    def busy(self) -> bool:
        """Work in hand: the loop polls for events instead of waiting a slice for them."""
        return False

    def configure(self) -> None:
        """Called once after the constructor, before the loop: what may spin or wait on the graph (a claim settled,
        a run folder opened). The constructor only declares; a ValueError here is a refusal (exit 2)."""

    def step(self) -> None:
        """Called after every spin slice: a slice of the node's own work (an evaluation, a generation's upkeep)."""

    def work_in_hand(self) -> bool:
        """Whether a stop signal interrupts work (exit 128 + signal) or finds nothing to interrupt (exit 0)."""
        return True

    def close(self) -> None:
        """Called once before the node is destroyed, however the loop ended (checkpoints, summaries)."""

    def log_line(self, level: str, text: str) -> None:
        """A line in the node's log at ``level`` (``warning`` or ``info``): the log callback of ROS-free parts."""
        if level == "warning":  # one call site per severity: rclpy refuses a second severity from one line
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)


def run_node(make_node: Callable[[], SuiteNode], argv: list[str] | None = None) -> int:
    """Start rclpy, build the node, spin until it finishes or a signal arrives; returns the exit code.

    A node that is not busy waits up to its ``idle_wait_s`` for events (a message or a timer wakes it at once);
    each wait costs CPU in rclpy, which evaluators on the same cores would otherwise have."""
    argv = sys.argv if argv is None else argv
    global STOP
    stopper = STOP = Stopper()
    domain, discovery = isolation_defaults()
    retain_freed_memory()  # before the participant: each message's buffers reuse the last one's pages
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        try:
            node = make_node()
            node.configure()
        except ValueError as exc:  # a setting or a claim refused: say which and why, no traceback
            print(f"error: {exc}", file=sys.stderr, flush=True)
            if node is not None:  # (refused in configure: what close() records says so)
                node.stop_reason = f"error: refused: {exc}"
            code = 2
            return code
        node.get_logger().info(f"on ROS_DOMAIN_ID={domain}, discovery range {discovery}")
        executor = SingleThreadedExecutor()
        executor.add_node(node)  # once: rclpy.spin_once adds and removes it on every call, waking twice a turn
        while rclpy.ok() and not stopper.requested and not node.finished:
            # A node with work in hand only polls; an idle one waits up to its idle_wait_s for events.
            spin_ready(executor, 0.0 if node.busy else node.idle_wait_s)
            node.step()
        executor.remove_node(node)
        executor.shutdown()
        # Stopped by a signal with work in hand: the shell convention 128 + signal (130 for SIGINT, 143 for SIGTERM);
        # a node with nothing to interrupt (an idle evaluator, the policy server) stopped cleanly: 0.
        if stopper.requested:
            code = 128 + stopper.signum if node.work_in_hand() else 0
        else:
            code = int(node.exit_code)
    except KeyboardInterrupt:
        code = 130
    except Exception as exc:  # a fault of the node: its close() records why (the evolver: in summary.json)
        traceback.print_exc()
        if node is not None:
            node.stop_reason = f"error: {exc!r}"
        code = 1
    finally:
        if node is not None:
            node.close()
            node.get_logger().info(cpu_line())
        with TeardownWatchdog(lambda: code):
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


TEARDOWN_S = 2.0
"""The longest rclpy's teardown (the node destroyed, the context shut down) may take once the node has closed."""


class TeardownWatchdog:
    """Bounds rclpy's teardown: once a node has closed (all it writes is written) its process exits with its code
    even where ``destroy_node`` or the context's shutdown does not return (seen: a recorder of a stopped bringup held
    for 5 s, until its SIGKILL, on a loaded machine). The shared-memory segments its DDS participant made are
    removed first, as the participant would have (the lock files of its ports are kept: Fast DDS reuses them)."""

    def __init__(self, code: Callable[[], int], seconds: float = TEARDOWN_S) -> None:
        self.code, self.seconds = code, seconds
        self.done = threading.Event()

    def __enter__(self) -> TeardownWatchdog:
        threading.Thread(target=self._watch, name="teardown-watchdog", daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        self.done.set()

    def _watch(self) -> None:
        if self.done.wait(self.seconds):
            return
        print(f"rclpy's teardown did not end within {self.seconds:g} s; exiting", file=sys.stderr, flush=True)
        for path in own_shm_segments():
            try:
                os.unlink(path)
            except OSError:
                pass
        sys.stdout.flush()
        os._exit(self.code())


def own_shm_segments(maps: str = "/proc/self/maps") -> list[str]:
    """The Fast DDS shared-memory segments this process maps (its ports' lock files left out)."""
    try:
        lines = open(maps).read().splitlines()
    except OSError:
        return []
    paths = {line.split(None, 5)[5] for line in lines if len(line.split(None, 5)) == 6}
    return sorted(p for p in paths if p.startswith("/dev/shm/") and ("fastrtps_" in p or "fast_datasharing" in p)
                  and "fastrtps_port" not in p)


DRAIN_S = 0.1
"""How long :func:`spin_ready` goes on taking what is ready before the loop's own upkeep (checked between waits)."""


def spin_ready(executor, timeout_sec: float, budget_s: float = DRAIN_S) -> int:
    """Wait up to ``timeout_sec`` for an event, then run what is ready, wait after wait (a wait without a timeout
    each), until a wait finds nothing or ``budget_s`` has passed; returns how many callbacks ran. A burst (a hundred
    hosts' heartbeats, replies after a long step, a subscription's backlog: one message a wait) is taken in one turn
    of the loop, before its upkeep (:meth:`SuiteNode.step`), instead of a message a turn with the upkeep between
    each. The budget is checked only once a wait's callbacks are all run: rclpy's executor holds the entities of a
    wait in use until then, and a node destroying one of them meanwhile (a departed evaluator's work topic) would
    wait for it forever."""
    ran, wait, start = 0, timeout_sec, time.monotonic()
    while True:
        before = ran
        try:
            while True:  # a wait's callbacks: with no timeout, its generator ends by raising TimeoutException
                handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=wait)
                handler()
                if handler.exception() is not None:
                    raise handler.exception()
                handler.result()
                ran += 1
                if wait != 0.0:  # the first wait may block: waits without a timeout go on (dropping this one)
                    break
        except TimeoutException:
            pass
        except ShutdownException:
            return ran
        if wait != 0.0 and ran > before:
            wait, start = 0.0, time.monotonic()
            continue
        if ran == before or time.monotonic() - start >= budget_s:
            return ran
        wait = 0.0


CPU_LINE = "process cpu: user {user:.3f} s, system {system:.3f} s"
"""The last line a node logs: its process's CPU time, DDS threads included (benchmarks/system_throughput.py reads
it from each node's log)."""


def cpu_line() -> str:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return CPU_LINE.format(user=usage.ru_utime, system=usage.ru_stime)


def cpu_seconds(log: str) -> float | None:
    """The CPU seconds (user + system) a node's log reports in its :data:`CPU_LINE`, or None if it has none."""
    found = _line_pattern(CPU_LINE).search(log)
    return float(found["user"]) + float(found["system"]) if found else None


LIVENESS_LINE = ("liveness: {heartbeats} heartbeats read from {evaluators} evaluators, gap p50 {gap_p50:.3f} s, "
                 "p99 {gap_p99:.3f} s, max {gap_max:.3f} s; loop turns p99 {turn_p99:.3f} s, max {turn_max:.3f} s; "
                 "a heartbeat read after its arrival p99 {lag_p99:.3f} s, max {lag_max:.3f} s")
"""The evolver's line as it exits: the intervals between two heartbeats of one evaluator as its loop read them,
between two turns of its loop, and how long a heartbeat waited in the process to be read (benchmarks/fleet.py reads
it from the evolver's log)."""


def liveness(log: str) -> dict[str, float] | None:
    """The figures of a log's :data:`LIVENESS_LINE`, by name, or None if it has none."""
    found = _line_pattern(LIVENESS_LINE).search(log)
    return {name: float(value) for name, value in found.groupdict().items()} if found else None


EPISODE_LINE = "episodes: {seconds:.3f} s in {jobs} jobs"
"""An evaluator's line as it exits: the seconds of every job its workers ran (training and held-out), summed
over them, each by its own clock (benchmarks/run_profile.py reads it from each evaluator's log)."""


def episode_seconds(log: str) -> float | None:
    """The episode seconds a node's log reports in its :data:`EPISODE_LINE`, or None if it has none."""
    found = _line_pattern(EPISODE_LINE).search(log)
    return float(found["seconds"]) if found else None


def _line_pattern(line: str) -> re.Pattern:
    """A regular expression for the lines written by ``line.format(...)`` with numbers, each field a named group."""
    return re.compile("".join(re.escape(text) + (rf"(?P<{name}>[\d.]+)" if name else "")
                              for text, name, _, _ in string.Formatter().parse(line)))


LOG_STAMP = re.compile(r"^\[[A-Z]+\] \[(?P<stamp>\d+\.\d+)\]", re.MULTILINE)
"""When a line of a node's log was logged (seconds since the epoch), in rclpy's default console format."""


def log_stamps(log: str) -> list[float]:
    """The time of every line of a node's log that says when it was logged, in order."""
    return [float(m["stamp"]) for m in LOG_STAMP.finditer(log)]
