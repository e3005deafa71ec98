"""The pose conversions and the frames of canonical labels, by the names every front end uses.

Names only (no numpy): :mod:`pimech.labels` runs them; the CLI's commands,
the service's routes and the client are built from these tuples.
"""

from __future__ import annotations

#: The pose conversions: model frame to the PA frame, back, and to one canonical label per appearance.
OPERATIONS = ("to-principal", "to-original", "canonicalize")
#: The frames canonical labels can be expressed in.
FRAMES = ("principal", "model")
