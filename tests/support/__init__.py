"""Test helpers: analytic shapes, files in every format, real servers."""
