import numerics

numerics.pin()  # before anything imports numpy

import json  # noqa: E402
import os  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import survivors  # noqa: E402
import tiers  # noqa: E402

from amfea_ros.core import UnifiedSpace  # noqa: E402

# The suites' goal sets (amfea_ros.envs.metaworld_env.suite_tasks) in a cache of the tests' own, shared by the
# pytest workers and every process a test starts, not the user's ~/.cache
os.environ.setdefault("AMFEA_CACHE_DIR", os.path.join(tempfile.gettempdir(), f"amfea_ros-tests-{os.getuid()}"))


@pytest.fixture
def hetero_space() -> UnifiedSpace:
    """Three tasks of depth 3, 4 and 2 with different widths; two shared layers, the rest task-specific."""
    return UnifiedSpace([(5, 7, 6, 3), (5, 4, 9, 6, 3), (5, 8, 3)], shared_layers=2)


DURATIONS = Path(__file__).with_name("durations.json")
"""Seconds per test file in a whole run of the suite, written by ``make test-durations`` (AMFEA_TEST_DURATIONS=1):
how the files are ordered for pytest-xdist."""


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the main process: its workers and their processes inherit the mark
        survivors.mark_session()
    for tier in tiers.TIERS:
        config.addinivalue_line("markers", f"{tier}: test tier (tests/tiers.py)")
    if hasattr(config.option, "loadscopereorder"):  # pytest-xdist hands out files in the order collected below
        config.option.loadscopereorder = False
    if os.environ.get("AMFEA_TEST_DURATIONS") and not hasattr(config, "workerinput"):
        config.pluginmanager.register(_DurationRecorder(), "amfea-test-durations")


def pytest_collection_modifyitems(config, items):
    heaviest: dict[str, int] = {}  # file -> the index in TIERS of its heaviest test
    for item in items:
        tier = tiers.tier_of(item) if hasattr(item, "function") and hasattr(item, "module") else "unit"
        item.add_marker(getattr(pytest.mark, tier))
        path = item.nodeid.split("::", 1)[0]
        heaviest[path] = max(heaviest.get(path, 0), tiers.TIERS.index(tier))
    # The longest files first, each file's own order kept: under pytest-xdist (make test: whole files per worker,
    # handed out in this order) a long file started last would run alone at the end while the others idle. A file
    # not in DURATIONS counts as the median measured file of its heaviest tier (ROS, Metaworld, unit).
    measured = _durations()
    by_tier = {t: [s for f, s in measured.items() if heaviest.get(f) == t] for t in range(len(tiers.TIERS))}
    guess = {t: statistics.median(v) if v else float(t) for t, v in by_tier.items()}

    def seconds(path: str) -> float:
        return measured.get(path, guess[heaviest[path]])

    items.sort(key=lambda item: (-seconds(path := item.nodeid.split("::", 1)[0]), path))


def _durations() -> dict[str, float]:
    try:
        return {str(k): float(v) for k, v in json.loads(DURATIONS.read_text()).items()}
    except (OSError, ValueError, AttributeError):
        return {}


class _DurationRecorder:
    """``make test-durations``: each test's setup, call and teardown time summed per file (on pytest-xdist's
    controller, from the workers' reports); a whole run that passed rewrites DURATIONS."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def pytest_runtest_logreport(self, report) -> None:
        path = report.nodeid.split("::", 1)[0]
        self.seconds[path] = self.seconds.get(path, 0.0) + report.duration

    def pytest_sessionfinish(self, session, exitstatus) -> None:
        if exitstatus == 0 and self.seconds:
            text = json.dumps({f: round(s, 1) for f, s in sorted(self.seconds.items())}, indent=1)
            DURATIONS.write_text(text + "\n")


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """make test-fast (AMFEA_UNIT_ONLY): a unit test that reaches ROS or a MuJoCo scene fails (tests/tiers.py)."""
    if os.environ.get("AMFEA_UNIT_ONLY") and item.get_closest_marker("unit"):
        with tiers.Guard():
            return (yield)
    return (yield)


def pytest_sessionfinish(session, exitstatus):
    """The suite leaves nothing running (tests/survivors.py): a process it started that outlives it fails the
    session, named, and is stopped by its PID."""
    if hasattr(session.config, "workerinput"):
        return
    left = survivors.survivors(os.environ[survivors.MARK])
    if left:
        survivors.stop(left)
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        lines = [f"  pid {pid}: {command[:200]}" for pid, command in sorted(left.items())]
        if reporter is not None:
            reporter.write_line("processes of the suite outlived it (stopped now):\n" + "\n".join(lines), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
