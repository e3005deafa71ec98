"""The decision rule: when a moved copy counts as the same shape.

Real CAD models are "symmetric up to small details": people annotating
pose datasets call a part symmetric when a notch, a hole, a screw head or
lettering is all that breaks it. Measured on real T-LESS and ITODD models
with exact point-to-surface distances, annotated symmetries leave at most
~10 % of the surface farther than 2 % of the diameter from the surface and
deviate by ≤ 0.65 % of the diameter on average (discrete axes leave at most
4 % of the surface farther than 2 % of the diameter, parts that are
continuously symmetric up to details 10–12.5 % at their worst angle), while
the nearest rotations that are not symmetries leave 15–45 % of it out and
deviate by 0.8–4 % on average. So a rotation is a symmetry when, over both
the moved and the inversely moved surface samples (area-uniform),

* the fraction of the surface farther than ``tolerance × diameter`` (2 %) is
  at most ``detail_area`` (15 %): the details, and
* the mean distance is at most half the tolerance (1 %), so that the
  details ignored stay details: at most ~7 % of the diameter deep on average.

The **margin** is how far a decision is from its limits,
``min(1 − outside/detail_area, 1 − mean/mean_limit)``: positive when
accepted, and small when the call was close.

A decision is **exact** when at most :data:`thresholds.exact_area` of the surface lies
beyond a quarter of the tolerance (for a point cloud: no more than its own
noise floor puts there, plus that). Exactness decides between nested
hypotheses (see :func:`prefer_exact`): a car rim with five spokes passes a
generic rotation up to its spokes (5 % of its surface), but its 5-fold
rotation is exact — the spokes are structure, not details.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..thresholds import thresholds


@dataclass(frozen=True)
class Statistics:
    """Decision statistics of ``k`` motions (model units, area fractions)."""

    mean: NDArray[np.float64]
    outside: NDArray[np.float64]
    exact: NDArray[np.float64]
    high: NDArray[np.float64]
    chamfer: NDArray[np.float64]


@dataclass(frozen=True)
class Rule:
    """The limits in model units for one model (see the module text).

    Attributes
    ----------
    distance : float
        ``tolerance × diameter``.
    detail_area : float
    mean_limit : float
        ``thresholds.mean_ratio × distance``.
    """

    distance: float
    detail_area: float
    mean_limit: float
    #: Fraction beyond a quarter tolerance that still counts as exact.
    exact_area: float = thresholds.exact_area

    @classmethod
    def for_model(cls, tolerance: float, detail_area: float, diameter: float,
                  floor: NDArray[np.float64] | None = None) -> Rule:
        """The rule of a model; ``floor`` (clouds) raises the exactness allowance by its noise."""
        distance = tolerance * diameter
        noise = 0.0 if floor is None or floor.size == 0 else float((floor > 0.25 * distance).mean())
        return cls(distance, detail_area, thresholds.mean_ratio * distance, thresholds.exact_area + 1.5 * noise)

    def statistics(self, distances: NDArray[np.float64]) -> Statistics:
        """From ``(k, 2m)`` distances (forward half, then backward half)."""
        m = distances.shape[1] // 2
        return Statistics(
            mean=distances.mean(axis=1),
            outside=(distances > self.distance).mean(axis=1),
            exact=(distances > 0.25 * self.distance).mean(axis=1),
            high=np.quantile(distances, 0.998, axis=1),
            chamfer=distances[:, :m].mean(axis=1) + distances[:, m:].mean(axis=1),
        )

    def margin(self, stats: Statistics, slack: float = 1.0) -> NDArray[np.float64]:
        """Per motion: > 0 accepted (within ``slack`` times the limits)."""
        area = max(self.detail_area, 1e-12) * slack
        return np.minimum(1.0 - stats.outside / area, 1.0 - stats.mean / (self.mean_limit * slack))

    def passes(self, stats: Statistics, slack: float = 1.0) -> NDArray[np.bool_]:
        return self.margin(stats, slack) > 0.0

    def is_exact(self, stats: Statistics) -> NDArray[np.bool_]:
        return stats.exact <= self.exact_area

    def to_dict(self, tolerance: float) -> dict[str, float]:
        return {"tolerance": tolerance, "distance": self.distance, "detail_area": self.detail_area,
                "mean_limit": self.mean_limit, "exact_area": self.exact_area,
                "exact_distance": 0.25 * self.distance}


def prefer_exact(candidates: list[tuple[float, bool]]) -> int:
    """Index of the hypothesis to keep among accepted, nested ones.

    ``candidates`` are ``(size, exact)`` of accepted hypotheses, each a
    subgroup of the larger ones (size ``inf`` for continuous). The largest
    exact one wins over larger inexact ones; without an exact one, the
    largest. (Details that break a larger group but fit a subgroup exactly
    are structure: a rim's spokes, a dodecagonal prism's edges.)
    """
    order = sorted(range(len(candidates)), key=lambda i: candidates[i][0], reverse=True)
    exact = [i for i in order if candidates[i][1]]
    return exact[0] if exact else order[0]
