import numerics

numerics.pin()  # before anything imports numpy

import os  # noqa: E402

import pytest  # noqa: E402
import tiers  # noqa: E402

from amfea_ros.core import UnifiedSpace  # noqa: E402


@pytest.fixture
def hetero_space() -> UnifiedSpace:
    """Three tasks of depth 3, 4 and 2 with different widths; two shared layers, the rest task-specific."""
    return UnifiedSpace([(5, 7, 6, 3), (5, 4, 9, 6, 3), (5, 8, 3)], shared_layers=2)


def pytest_configure(config):
    for tier in tiers.TIERS:
        config.addinivalue_line("markers", f"{tier}: test tier (tests/tiers.py)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if hasattr(item, "function") and hasattr(item, "module"):
            item.add_marker(getattr(pytest.mark, tiers.tier_of(item)))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """make test-fast (AMFEA_UNIT_ONLY): a unit test that reaches ROS or a MuJoCo scene fails (tests/tiers.py)."""
    if os.environ.get("AMFEA_UNIT_ONLY") and item.get_closest_marker("unit"):
        with tiers.Guard():
            return (yield)
    return (yield)
