import numerics

numerics.pin()  # before anything imports numpy

import pytest  # noqa: E402

from amfea_ros.core import UnifiedSpace  # noqa: E402


@pytest.fixture
def hetero_space() -> UnifiedSpace:
    """Three tasks of depth 3, 4 and 2 with different widths; two shared layers, the rest task-specific."""
    return UnifiedSpace([(5, 7, 6, 3), (5, 4, 9, 6, 3), (5, 8, 3)], shared_layers=2)
