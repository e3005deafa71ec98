"""Fixtures shared by every test module (they live in tests/support)."""

from __future__ import annotations

import pytest

pytest_plugins = ["tests.support.browser"]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """pytest-memray's ``limit_memory`` checks nothing unless memray tracks the run (``--memray``):
    without it a memory test would pass whatever it allocates, so it is skipped and says how to run it
    (``scripts/test.sh`` runs them in a second session, with ``--memray``)."""
    if config.getoption("memray", default=False) or config.getini("memray"):
        return
    skip = pytest.mark.skip(reason="a memory bound: measured only under --memray (scripts/test.sh runs it)")
    for item in items:
        if item.get_closest_marker("limit_memory") is not None:
            item.add_marker(skip)
