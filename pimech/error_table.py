"""The pose errors that ``pimech bop eval`` scores, with the thresholds of correctness of each
BOP protocol: BOP19's 6D localisation and BOP 2024/2025's 6D detection.

Plain Python (no numpy): the command line's ``--errors`` and the scores' names are built
from it without loading the evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ErrorKind:
    """One pose error of a protocol: its thresholds of correctness, on the normalised error."""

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
#: A ground truth counts when it is at least this visible: BOP 2024/2025's visib_gt_min, and the
#: visibility BOP19's targets files count instances by.
VISIB_GT_MIN = 0.1
#: Where the symmetries of the errors come from by name: the dataset's models_info.json, or
#: pimech's analysis of each model (cached); else a models_info.json-like file.
SYMMETRY_SOURCES = ("models_info", "detected")


#: BOP 2024/2025's errors of 6D detection (``eval_bop24_pose.py``): MSSD over the diameter at
#: ``np.arange(0.05, 0.51, 0.05)`` (these floats, 0.15000000000000002 among them), MSSD in mm at
#: 2-20 mm, MSPD at 5-50 px (scaled as BOP19's).
DETECTION_ERRORS = {e.name: e for e in (
    ErrorKind("mssd", tuple(0.05 + k * 0.05 for k in range(10)),
              "Maximum Symmetry-aware Surface Distance, over the object's diameter"),
    ErrorKind("mssd_mm", tuple(float(k) for k in range(2, 21, 2)),
              "Maximum Symmetry-aware Surface Distance, in mm"),
    ErrorKind("mspd", tuple(5.0 * k for k in range(1, 11)),
              f"Maximum Symmetry-aware Projection Distance, in px x {MSPD_REFERENCE_WIDTH:g} / image width"),
)}
#: 6D detection scores at most this many estimates of an image, those of highest score
#: (``max_num_estimates_per_image``), more for the datasets named here.
MAX_ESTIMATES_PER_IMAGE = 100
MAX_ESTIMATES_PER_IMAGE_BY_DATASET = {"xyzibd": 200}


@dataclass(frozen=True)
class Protocol:
    """A BOP evaluation protocol: its name, its targets file and what it scores."""

    name: str
    targets_file: str
    description: str
    #: Its visib_gt_min: BOP19's ``-1`` takes each target's inst_count most visible ground
    #: truths (its targets file counted those at least VISIB_GT_MIN visible).
    visib_gt_min: float


#: The protocols of ``pimech bop eval --protocol``, by name; a dataset's default is the one whose
#: targets file it holds (BOP19's where it holds both, or neither).
PROTOCOLS = {p.name: p for p in (
    Protocol("bop19", "test_targets_bop19.json",
             "6D localisation: average recall of VSD, MSSD and MSPD (eval_bop19_pose.py)", -1.0),
    Protocol("bop24", "test_targets_bop24.json",
             "6D detection: mAP over MSSD, MSSD in mm and MSPD (eval_bop24_pose.py; BOP 2024 and 2025)",
             VISIB_GT_MIN),
)}
