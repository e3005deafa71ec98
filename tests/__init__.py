"""pimech test suite."""
