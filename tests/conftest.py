"""Shared test fixtures: the shared data folder (``/work/shared`` beside the repository)."""

from pathlib import Path

import pytest

#: The folder shared between the project's checkouts: the paper and its data (lilium).
SHARED = Path(__file__).resolve().parents[1] / ".." / "shared"
LILIUM = SHARED / "data" / "lilium" / "lilium.net"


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
