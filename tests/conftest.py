"""Fixtures shared by every test module (they live in tests/support)."""

pytest_plugins = ["tests.support.browser"]
