"""The pose errors that ``pimech bop eval`` scores, with BOP19's thresholds of correctness.

Plain Python (no numpy): the command line's ``--errors`` and the scores' names are built
from it without loading the evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ErrorKind:
    """One pose error of BOP19: its thresholds of correctness, on the normalised error."""

    name: str
    thresholds: tuple[float, ...]
    description: str


#: The errors pimech scores, by name.
ERRORS = {e.name: e for e in (
    ErrorKind("mssd", tuple(round(0.05 * k, 2) for k in range(1, 11)),
              "Maximum Symmetry-aware Surface Distance, over the object's diameter"),
    ErrorKind("mspd", tuple(5.0 * k for k in range(1, 11)),
              "Maximum Symmetry-aware Projection Distance, in px x 640 / image width"),
)}
#: A valid ground truth is at least this visible (BOP19's visib_gt_min).
VISIB_GT_MIN = 0.1
#: Where the symmetries of the errors come from by name (else: a models_info.json-like file).
SYMMETRY_SOURCES = ("models_info",)
