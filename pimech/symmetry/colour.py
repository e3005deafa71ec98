"""Colour in the deviations: a moved copy must land on the same colour.

In the appearance convention (:mod:`pimech.appearance`) a rotation is a
symmetry only if every moved surface sample lands on the surface *and* on
its own colour there. The colour difference ``ΔE`` of a sample and the
surface colour where its copy lands becomes a length, so that the decision
rule (:mod:`.rule`), its margin, the flags, the alternatives and the
evidence treat a wrongly coloured patch as they treat a patch off the
surface::

    colour deviation = tolerance × max(ΔE − ½ ΔE_tol, 0) / (½ ΔE_tol)

capped at ``colour_cap`` tolerances; a sample's deviation is the larger of
its distance and its colour deviation. Differences up to half the colour
tolerance count for nothing: what exposure, white balance and baked-in
shading make of one colour (a uniform shift of a few ΔE must not fail the
mean limit of a symmetry everywhere). A patch off by the colour tolerance
counts as off by the distance tolerance: beyond it, a detail if it is
small, a broken symmetry if it is not; two print colours (ΔE 20-80) count
as 3-15 tolerances, as deep as a spout.

The **colour tolerance** is ``thresholds.colour_tolerance`` ΔE — a
difference any camera tells apart under the lighting of a pose dataset
(a just-noticeable difference is about 1-2.3 ΔE; exposure and white balance
move a colour by a few) — or ``colour_noise_ratio`` times the model's own
colour noise, where that is larger. The **noise** is measured on the model
itself, as the geometric noise floor is: the median ΔE between each
decision sample and its nearest neighbouring sample, the colour variation
the model shows within one sample spacing (a scan's speckle, a texture's
grain), which no rotation can be asked to reproduce.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..appearance import Appearance, colour_difference
from ..thresholds import thresholds


class SurfaceColour:
    """The colour field of one model at the scale of its decision samples.

    Parameters
    ----------
    appearance : Appearance
        A mesh's, or a point cloud's (each point a primitive of one corner).
    level : (m,) int or None
        Per face, the mip level a texture is read on: the one whose texels are
        as large as the decision samples' spacing
        (:meth:`pimech.appearance.Appearance.levels`); ``None`` without a texture.
    distance : float
        The distance tolerance (model units) a colour tolerance counts as.
    """

    def __init__(self, appearance: Appearance, level: NDArray[np.int64] | None, distance: float) -> None:
        self.appearance = appearance
        self.level = level
        self.distance = distance
        self.noise = 0.0
        self.tolerance = thresholds.colour_tolerance

    def lab(self, faces: NDArray[np.int64], bary: NDArray[np.float64]) -> NDArray[np.float32]:
        """CIELAB at ``(n,)`` faces and ``(n, 3)`` barycentric coordinates (a cloud's: points, ``(n, 1)``)."""
        return self.appearance.lab(faces, bary, self.level)

    def measure_noise(self, points: NDArray[np.float64], lab: NDArray[np.float32]) -> None:
        """Set the noise and the tolerance from the decision samples ``(n, 3)`` and their colours."""
        if points.shape[0] < 2:
            return
        _, j = cKDTree(points).query(points, 2)
        self.noise = float(np.median(colour_difference(lab, lab[j[:, 1]])))
        self.tolerance = max(thresholds.colour_tolerance, thresholds.colour_noise_ratio * self.noise)

    def deviation(self, own: NDArray[np.float32], landed: NDArray[np.float32]) -> NDArray[np.float64]:
        """The colour deviation (model units) of samples of colour ``own`` landing on ``landed``."""
        allowance = 0.5 * self.tolerance
        excess = np.maximum(colour_difference(own, landed, thresholds.colour_shading) - allowance, 0.0) / allowance
        return self.distance * np.minimum(excess, thresholds.colour_cap)

    def to_dict(self) -> dict[str, float]:
        """The colour limits, for the report's rule."""
        return {"colour_tolerance": self.tolerance, "colour_noise": self.noise,
                "lightness_weight": float(thresholds.colour_lightness_weight)}
