"""Fixtures shared by every test module (they live in tests/support)."""

from __future__ import annotations

import pytest

pytest_plugins = ["tests.support.browser"]

#: The fast lane (``pytest -m "not slow"``) leaves out what starts other programs or analyses many
#: models: every test of these modules (a served uvicorn, a Dask cluster, the BOP toolkit's scripts,
#: a container, training, corpora of models, the fuzzer, fresh interpreters) ...
SLOW_MODULES = frozenset({
    "tests/service", "tests/test_trust.py", "tests/test_datasets.py", "tests/test_bop_eval.py",
    "tests/test_bop24.py", "tests/test_experiment.py", "tests/test_real_models.py", "tests/test_fuzz.py",
    "tests/test_container.py", "tests/test_audit.py", "tests/test_quiet.py", "tests/test_memory_ceiling.py",
    "tests/test_given.py",
})
#: ... and every test that drives a browser.
SLOW_FIXTURES = frozenset({"browser"})


def _is_slow(item: pytest.Item) -> bool:
    path = item.nodeid.split("::")[0]
    return (any(path == m or path.startswith(m + "/") for m in SLOW_MODULES)
            or bool(SLOW_FIXTURES & set(getattr(item, "fixturenames", ()))))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the slow tests (:data:`SLOW_MODULES`); pytest-memray's ``limit_memory`` checks nothing
    unless memray tracks the run (``--memray``): without it a memory test would pass whatever it
    allocates, so it is skipped and says how to run it (``scripts/test.sh`` runs them in a second
    session, with ``--memray``)."""
    slow = pytest.mark.slow
    for item in items:
        if _is_slow(item):
            item.add_marker(slow)
    if config.getoption("memray", default=False) or config.getini("memray"):
        return
    skip = pytest.mark.skip(reason="a memory bound: measured only under --memray (scripts/test.sh runs it)")
    for item in items:
        if item.get_closest_marker("limit_memory") is not None:
            item.add_marker(skip)
