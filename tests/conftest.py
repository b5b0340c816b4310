import numerics

numerics.pin()  # before anything imports numpy

import os  # noqa: E402
import tempfile  # noqa: E402

import pytest  # noqa: E402
import tiers  # noqa: E402

from amfea_ros.core import UnifiedSpace  # noqa: E402

# The suites' goal sets (amfea_ros.envs.metaworld_env.suite_tasks) in a cache of the tests' own, shared by the
# pytest workers and every process a test starts, not the user's ~/.cache
os.environ.setdefault("AMFEA_CACHE_DIR", os.path.join(tempfile.gettempdir(), f"amfea_ros-tests-{os.getuid()}"))


@pytest.fixture
def hetero_space() -> UnifiedSpace:
    """Three tasks of depth 3, 4 and 2 with different widths; two shared layers, the rest task-specific."""
    return UnifiedSpace([(5, 7, 6, 3), (5, 4, 9, 6, 3), (5, 8, 3)], shared_layers=2)


def pytest_configure(config):
    for tier in tiers.TIERS:
        config.addinivalue_line("markers", f"{tier}: test tier (tests/tiers.py)")


def pytest_collection_modifyitems(config, items):
    heaviest: dict[str, int] = {}  # file -> the index in TIERS of its heaviest test
    for item in items:
        tier = tiers.tier_of(item) if hasattr(item, "function") and hasattr(item, "module") else "unit"
        item.add_marker(getattr(pytest.mark, tier))
        path = item.nodeid.split("::", 1)[0]
        heaviest[path] = max(heaviest.get(path, 0), tiers.TIERS.index(tier))
    # Files with ROS tests first, then those with Metaworld scenes, each file's own order kept: under pytest-xdist
    # (make test: whole files per worker, handed out in this order) a long file started last would run alone at the
    # end while the other worker idles.
    items.sort(key=lambda item: -heaviest[item.nodeid.split("::", 1)[0]])


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """make test-fast (AMFEA_UNIT_ONLY): a unit test that reaches ROS or a MuJoCo scene fails (tests/tiers.py)."""
    if os.environ.get("AMFEA_UNIT_ONLY") and item.get_closest_marker("unit"):
        with tiers.Guard():
            return (yield)
    return (yield)
