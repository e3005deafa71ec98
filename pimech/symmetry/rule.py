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
  details ignored stay details: at most ~7 % of the diameter deep on average,
* and the deepest of them (the ``depth_quantile`` deviation) is at most
  ``depth_ratio`` tolerances (13 % of the diameter): a spout is not a detail.

The **margin** is how far a decision is from its limits,
``min(1 − outside/detail_area, 1 − mean/mean_limit, 1 − depth/depth_limit)``: positive when
accepted, and small when the call was close.

A decision is **exact** when at most :data:`thresholds.exact_area` of the surface lies
beyond a quarter of the tolerance (for a point cloud: no more than its own
noise floor puts there, plus that). Exactness decides between nested
hypotheses (see :func:`prefer_subgroup`): a car rim with five spokes passes a
generic rotation up to its spokes (5 % of its surface), but its 5-fold
rotation is exact — the spokes are structure, not details.

**Firm or a judgement call.** "Symmetric up to details" is a judgement:
annotated T-LESS parts whose details matter and household objects whose
handle, spout or grip does not (a mug, a watering can) deviate alike. A
passing decision is *firm* when its details are small on every count
(:meth:`Rule.firm`): little area (``firm_area`` of the surface beyond the
tolerance), shallow (the ``depth_quantile`` deviation within ``firm_depth``)
and no more spread than noise (the mean at most ``firm_excess`` above the
median, the median at most that above the noise floor). The rule of
:meth:`Rule.conservative` accepts firm decisions
only: it gives the *conservative* group, which calls nothing a detail.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..thresholds import thresholds
from .result import FoldTest


@dataclass(frozen=True)
class Statistics:
    """Decision statistics of ``k`` motions (model units, area fractions)."""

    mean: NDArray[np.float64]
    outside: NDArray[np.float64]
    exact: NDArray[np.float64]
    median: NDArray[np.float64]
    depth: NDArray[np.float64]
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
    depth_limit : float
        ``thresholds.depth_ratio × distance``: how deep a detail may be.
    exact_area : float
        Fraction beyond ``exact_distance × distance`` that still counts as exact.
    firm_area, firm_depth, firm_excess : float
        The limits of a firm decision (see the module text).
    noise : float
        The median deviation an exact symmetry shows (a cloud's noise, a
        scan's; 0 for an exact mesh).
    strict : bool
        Accept firm decisions only (the conservative group), except for the ``allowed`` folds.
    """

    distance: float
    detail_area: float
    mean_limit: float
    depth_limit: float
    exact_area: float
    firm_area: float
    firm_depth: float
    firm_excess: float
    noise: float = 0.0
    strict: bool = False
    #: Folds (``None``: continuous) whose judgement calls a strict rule accepts all the same:
    #: the groups between the conservative and the largest one (:mod:`.review`).
    allowed: frozenset[int | None] = frozenset()
    #: Prefer an exact subgroup over a larger group that fits up to details (:func:`prefer_subgroup`);
    #: off, the larger group is found, to be offered where the subgroup is a half-turn.
    prefer_exact: bool = True

    @classmethod
    def for_model(cls, tolerance: float, detail_area: float, diameter: float,
                  floor: NDArray[np.float64] | None = None) -> Rule:
        """The rule of a model; ``floor`` (clouds) raises the exactness allowance by its noise."""
        t = thresholds
        distance = tolerance * diameter
        noisy = np.zeros(0) if floor is None else floor
        share = float((noisy > t.exact_distance * distance).mean()) if noisy.size else 0.0
        noise = float(np.median(noisy)) if noisy.size else 0.0
        return cls(distance, detail_area, t.mean_ratio * distance, t.depth_ratio * distance,
                   t.exact_area + t.noise_allowance * share, t.firm_area_ratio * detail_area,
                   t.firm_depth_ratio * distance, t.firm_excess_ratio * distance, noise)

    def conservative(self, allowed: frozenset[int | None] = frozenset()) -> Rule:
        """The same limits, accepting firm decisions only (and judgement calls of the ``allowed`` folds)."""
        return replace(self, strict=True, allowed=allowed)

    def judges(self, fold: int | None) -> bool:
        """Does this rule refuse judgement calls on ``fold``?"""
        return self.strict and fold not in self.allowed

    def widened(self, test: FoldTest) -> Rule:
        """Limits through which a recorded ``test`` that missed by its details' area or mean
        passes (its depth stays bounded): the group it would add."""
        grow = 1.0 + thresholds.close_margin
        return replace(self, detail_area=max(self.detail_area, test.outside * grow),
                       mean_limit=max(self.mean_limit, test.mean * grow))

    def largest(self) -> Rule:
        """The same limits, keeping the largest accepted hypothesis on every axis."""
        return replace(self, prefer_exact=False)

    def with_noise(self, noise: float) -> Rule:
        return replace(self, noise=max(self.noise, noise))

    def relaxed(self) -> Rule:
        """Limits widened so that decisions within ``close_margin`` below zero pass."""
        grow = 1.0 + thresholds.close_margin
        return replace(self, detail_area=self.detail_area * grow, mean_limit=self.mean_limit * grow)

    def statistics(self, distances: NDArray[np.float64]) -> Statistics:
        """From ``(k, 2m)`` distances (forward half, then backward half)."""
        m = distances.shape[1] // 2
        return Statistics(
            mean=distances.mean(axis=1),
            outside=(distances > self.distance).mean(axis=1),
            exact=(distances > thresholds.exact_distance * self.distance).mean(axis=1),
            median=np.median(distances, axis=1),
            depth=np.quantile(distances, thresholds.depth_quantile, axis=1),
            chamfer=distances[:, :m].mean(axis=1) + distances[:, m:].mean(axis=1),
        )

    def margin(self, stats: Statistics, slack: float = 1.0) -> NDArray[np.float64]:
        """Per motion: > 0 within ``slack`` times the limits."""
        area = max(self.detail_area, 1e-12) * slack
        depth = max(self.depth_limit, 1e-300) * slack
        return np.minimum(np.minimum(1.0 - stats.outside / area, 1.0 - stats.mean / (self.mean_limit * slack)),
                          1.0 - stats.depth / depth)

    def passes(self, stats: Statistics, slack: float = 1.0) -> NDArray[np.bool_]:
        return self.margin(stats, slack) > 0.0

    def firm(self, stats: Statistics, slack: float = 1.0) -> NDArray[np.bool_]:
        """Per motion: are its details (if any) small on every count (within ``slack`` times the limits)?"""
        excess = self.firm_excess * slack
        return ((stats.outside <= self.firm_area * slack) & (stats.depth <= self.firm_depth * slack)
                & (stats.mean - stats.median <= excess) & (stats.median <= self.noise + excess))

    def accepts(self, stats: Statistics, fold: int | None, slack: float = 1.0) -> NDArray[np.bool_]:
        """The decision per motion of one ``fold`` (``None``: continuous): passes, and is firm
        where this rule judges the fold (:meth:`judges`).

        ``slack`` widens the limits for a coarse screen; firmness is screened
        within ``thresholds.firm_slack`` only: details that are a judgement on
        the coarse sampling stay one after refinement, and a strict run that
        refined every fold of a threaded rod would take seconds.
        """
        ok = self.passes(stats, slack)
        return ok & self.firm(stats, min(slack, thresholds.firm_slack)) if self.judges(fold) else ok

    def firm_test(self, test: FoldTest) -> bool:
        """:meth:`firm` on a recorded test's statistics (its worst angle, its deepest depth)."""
        one = np.array
        stats = Statistics(one([test.mean]), one([test.outside]), one([test.exact]), one([test.median]),
                           one([test.depth]), one([0.0]))
        return bool(self.firm(stats)[0])

    def is_exact(self, stats: Statistics) -> NDArray[np.bool_]:
        return stats.exact <= self.exact_area

    def to_dict(self, tolerance: float) -> dict[str, float]:
        return {"tolerance": tolerance, "distance": self.distance, "detail_area": self.detail_area,
                "mean_limit": self.mean_limit, "depth_limit": self.depth_limit, "exact_area": self.exact_area,
                "exact_distance": thresholds.exact_distance * self.distance, "firm_area": self.firm_area,
                "firm_depth": self.firm_depth, "firm_excess": self.firm_excess, "noise": self.noise,
                "close_margin": thresholds.close_margin}


def prefer_subgroup(candidates: list[tuple[float, bool, float]], distance: float) -> int:
    """Index of the hypothesis to keep among accepted, nested ones.

    ``candidates`` are ``(size, exact, mean)`` of accepted hypotheses, each a
    subgroup of the larger ones (size ``inf`` for continuous). The largest
    wins, unless an exact subgroup fits clearly better than every larger
    one: details that break a larger group but fit a subgroup exactly are
    structure (a rim's spokes, a dodecagonal prism's edges). "Clearly" means
    a mean deviation above ``subgroup_ratio`` times the subgroup's and by more
    than ``subgroup_gap`` of the tolerance ``distance``: noise can make one
    fold of a scanned can exact, not the continuous test twice as bad.
    """
    order = sorted(range(len(candidates)), key=lambda i: candidates[i][0], reverse=True)
    for k, i in enumerate(order):
        if not candidates[i][1]:
            continue
        mean = candidates[i][2]
        if all(fits_better(mean, candidates[j][2], distance) for j in order[:k]):
            return i
    return order[0]


def fits_better(mean: float, larger: float, distance: float) -> bool:
    """Does a subgroup with deviation ``mean`` fit clearly better than a larger group with ``larger``?

    Above ``subgroup_ratio`` times and by more than ``subgroup_gap`` of the
    tolerance ``distance``: noise can make one fold of a scanned can pass
    alone, not the continuous test twice as bad.
    """
    return larger > max(thresholds.subgroup_ratio * mean, mean + thresholds.subgroup_gap * distance)
