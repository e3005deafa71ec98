"""Every number that changes a result, in one place (cf. ``trimesh.tol``).

Relative thresholds are dimensionless; "of the diameter" thresholds are
multiplied by the model's diameter before use, so a model in millimetres and
the same model in metres take the same decisions. The analysis options a
user sets (the symmetry tolerance, the detail area, ...) are *not* here: they
are :class:`pimech.options.AnalysisOptions`.

:data:`ALGORITHM_VERSION` includes a digest of these values, so changing any
of them changes every object id and no cache serves a stale report.
"""

from __future__ import annotations

import hashlib
from dataclasses import astuple, dataclass


@dataclass(frozen=True)
class Thresholds:
    """Thresholds for validation, frame selection and symmetry decisions."""

    # ------------------------------------------------------------- validation
    #: A rotation is accepted when ``|R Rᵀ - I|_max`` is below this.
    #: BOP files store 8-9 significant digits, hence not 1e-12.
    orthonormal: float = 1e-5
    #: A face whose area is below ``zero_area * extent**2`` is dropped.
    zero_area: float = 1e-14
    #: Points are coplanar / collinear when the smallest / middle singular
    #: value of the centred coordinates is below this times the largest.
    flatness: float = 1e-9
    #: Coordinates beyond this magnitude (model units) are refused: float64
    #: keeps ~16 digits, so larger models lose the detail the frame needs.
    max_coordinate: float = 1e12
    #: Vertices closer than this times the model's extent are one vertex.
    #: float32 files resolve ~6e-8 of their extent, so distinct vertices of
    #: a stored model never merge, while the corners an STL repeats do.
    weld: float = 1e-9

    # ------------------------------------------------------------------ frame
    #: Two principal moments count as equal when their gap, relative to the
    #: largest moment, is below this. A symmetric model read from a float32
    #: file (STL, GLB, most PLY) has its equal moments split by up to ~1e-5;
    #: below 1e-3 the eigenvectors are too sensitive to mean anything, and
    #: the in-plane axes are chosen from the geometry instead.
    eigen_gap: float = 1e-3
    #: Entries of two frame signatures that differ by less than this (they are
    #: normalised to order one) are treated as equal and the next entry
    #: decides. Well above round-off (1e-13), well below any real difference.
    signature: float = 1e-8
    #: Angular harmonics of the in-plane mass profile (resolves 24-fold and more).
    harmonics: int = 36
    #: Concentration of the von Mises kernel of the spherical mass profile.
    sphere_kappa: float = 12.0
    #: Points kept (by a fixed stride, which moves with the model) for the
    #: profiles, and for the third and fourth moments.
    profile_points: int = 8_000
    moment_points: int = 200_000
    #: Meshes with more faces use one quadrature point per face instead of six.
    fine_rule_max_faces: int = 20_000

    # --------------------------------------------------------------- symmetry
    #: Surface samples per deviation measure (coarse screen, refinement, decision).
    coarse_samples: int = 160
    refine_samples: int = 1_000
    fine_samples: int = 4_000
    #: Surface samples indexed (KD-tree) for the coarse screen of a mesh.
    indexed_samples: int = 20_000
    #: Clouds larger than this are indexed through a fixed-stride subset.
    max_indexed_points: int = 400_000
    sampling_seed: int = 20240611
    #: The near-maximum deviation reported beside the mean (99.8th percentile).
    quantile: float = 0.998
    #: The coarse screen keeps a candidate whose statistics are within this
    #: factor of the limits (its axis is not refined yet).
    coarse_slack: float = 2.0
    #: Largest eigen-gap for which a shape is also searched as if isotropic.
    near_isotropic: float = 0.05
    #: Two group elements are one when no matrix entry differs by this:
    #: distinct elements of any group up to 60 elements (or D_n, n ≤ 60) differ
    #: by at least 2 sin(3°) ≈ 0.1 somewhere, estimated axes by ~1e-3.
    group_atol: float = 0.05

    # ---------------------------------------------------------------- labels
    #: Scores within this of the maximum count as tied (lowest index wins).
    tie: float = 1e-9

    def digest(self) -> str:
        """8 hex digits that change whenever any value here changes."""
        return hashlib.sha256(repr(astuple(self)).encode()).hexdigest()[:8]


thresholds = Thresholds()

#: Bump the number when a change of code alters any number in a report; the
#: digest follows the thresholds by itself.
ALGORITHM_VERSION = f"pimech-2.{thresholds.digest()}"
