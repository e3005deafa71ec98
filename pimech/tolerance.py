"""Every numerical threshold pimech uses, in one place (cf. ``trimesh.tol``).

Relative thresholds are dimensionless; "units of the diameter" thresholds are
multiplied by the model's diameter before use, so a model in millimetres and
the same model in metres take the same decisions.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Tolerance:
    """Thresholds for validation, frame selection and symmetry decisions."""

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

    #: A rotation matrix is accepted when ``|R Rᵀ - I|_max`` is below this.
    #: BOP files store 8-9 significant digits, hence not 1e-12.
    orthonormal: float = 1e-5

    #: A face whose area is below ``zero_area * diameter**2`` is dropped.
    zero_area: float = 1e-14

    #: Points are coplanar / collinear when the smallest / middle singular
    #: value of the centred coordinates is below this times the largest.
    flatness: float = 1e-9

    #: Coordinates beyond this magnitude (model units) are refused: float64
    #: keeps ~16 digits, so larger models lose the detail the frame needs.
    max_coordinate: float = 1e12

    #: Symmetry decision: a rotation is a symmetry when the near-maximum
    #: surface deviation (see ``symmetry``) exceeds its sampling floor by less
    #: than this many diameters. 1% details pass, 5% features break symmetry.
    symmetry: float = 0.025

    #: The mean deviation must stay below ``symmetry * symmetry_mean_ratio``
    #: diameters as well: a polygonal cross-section deviates a little
    #: everywhere (a 12-gon rotated by 15° by ~0.3% of the diameter on
    #: average) while a local detail deviates a lot in one place.
    symmetry_mean_ratio: float = 0.04

    def with_symmetry(self, symmetry: float) -> Tolerance:
        """A copy with another symmetry tolerance (units of the diameter)."""
        return replace(self, symmetry=symmetry)


tol = Tolerance()
