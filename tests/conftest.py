"""Shared test fixtures: the shared data folder (``/work/shared`` beside the repository)."""

import pytest
from helpers import LILIUM, SHARED


@pytest.fixture
def shared():
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} (the shared data folder) is absent")
    return SHARED


@pytest.fixture(scope="session")
def lilium():
    """The paper's lilium network (a disc: one boundary loop, two interior curves)."""
    if not LILIUM.is_file():
        pytest.skip(f"{LILIUM} (the lilium network) is absent")
    from curvejax.io import read_net

    return read_net(LILIUM)
