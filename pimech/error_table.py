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


#: MSPD's thresholds are in pixels of an image this wide (BOP19: 5-50 px x width / 640).
MSPD_REFERENCE_WIDTH = 640.0

#: The errors pimech scores, by name.
ERRORS = {e.name: e for e in (
    ErrorKind("vsd", tuple(round(0.05 * k, 2) for k in range(1, 11)),
              "Visible Surface Discrepancy, at each misalignment tolerance tau"),
    ErrorKind("mssd", tuple(round(0.05 * k, 2) for k in range(1, 11)),
              "Maximum Symmetry-aware Surface Distance, over the object's diameter"),
    ErrorKind("mspd", tuple(5.0 * k for k in range(1, 11)),
              f"Maximum Symmetry-aware Projection Distance, in px x {MSPD_REFERENCE_WIDTH:g} / image width"),
)}
#: VSD's misalignment tolerances tau, as fractions of the diameter (BOP19's vsd_taus).
VSD_TAUS = tuple(round(0.05 * k, 2) for k in range(1, 11))
#: VSD's tolerance delta of the visibility test, mm (BOP19's vsd_deltas: 15, 5 for ITODD).
VSD_DELTA = 15.0
#: A valid ground truth is at least this visible (BOP19's visib_gt_min).
VISIB_GT_MIN = 0.1
#: Where the symmetries of the errors come from by name: the dataset's models_info.json, or
#: pimech's analysis of each model (cached); else a models_info.json-like file.
SYMMETRY_SOURCES = ("models_info", "detected")
