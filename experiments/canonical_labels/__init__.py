"""What canonical labels do to a pose network: a reproducible CPU experiment.

``python -m experiments.canonical_labels [--quick] [--out DIR]``; see this
folder's README. ``data``, ``schemes`` and ``evaluate`` need numpy and pimech
only; ``train`` needs the ``experiments`` extra (JAX, optax, matplotlib).
"""
