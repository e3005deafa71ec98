"""Reproducible experiments built on pimech (run as ``python -m experiments.<name>``)."""
