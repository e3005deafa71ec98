"""Close calls: the conservative group, the alternatives a person should
consider, and one sentence that says why.

Detection runs once with the standard rule (:mod:`pimech.symmetry.rule`).
Three kinds of its decisions are close calls:

* a symmetry that passes only up to details that are not small on every
  count (passed, not firm; for a continuous one, details that do not go all
  around its axis, :mod:`pimech.symmetry.evidence`): detection runs again
  with the strict rule, and the *conservative* group it finds is reported —
  the largest group that holds without calling anything a detail;
* a symmetry rejected by less than ``thresholds.close_margin``: detection
  runs again with limits widened by that much;
* a continuous symmetry rejected only by details that go all around its
  axis (or cut in), on an axis no exact N ≥ 3-fold explains (a turned part
  with holes, slots and notches on every side), or one that holds but lost to
  an exact half-turn (its holes come in pairs): a *silent under-claim* unless
  flagged; detection runs again with the limits that let it pass (or keeping
  the largest group).

**The offer is a chain**: every group between the reported one and the
largest that passes up to details, nearest first — the strict rule is rerun
allowing the judgement calls of one fold at a time (a near-square box offers
``D2`` and ``C4`` before ``D4``), then the standard group, then the near
misses and under-claims. Each entry keeps its statistics, a ``reason`` and
its BOP entry.

A mesh's **noise floor** is what a scan's exact symmetries show: the
smallest median deviation among the decisions that pass (capped at
``noise_floor_ratio`` tolerances), so that a scanned block's 4-fold is not
a judgement call for the noise its 2-folds show as well.

A model with anything offered is flagged for review (``symmetry.review``);
canonical labels built on the reported group never merge poses that a
person would tell apart. Accepting an alternative is an override with its
BOP symmetries (:mod:`pimech.symmetry.given`). Every rerun repeats the
standard run's queries, which the oracle remembers; models without close
calls pay for one run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..thresholds import thresholds
from .groups import can_contain
from .result import AxisTest, FoldTest, SymmetryGroup
from .rule import Rule

if TYPE_CHECKING:
    from ..frame import Frame

Run = Callable[[Rule], "tuple[SymmetryGroup, Frame]"]


def _size(group: SymmetryGroup) -> tuple[int, int]:
    """Orders groups that contain one another: continuous above finite, then by elements."""
    return len(group.continuous_axes), len(group.discrete)


def _alternative(group: SymmetryGroup, frame: Frame, test: FoldTest, kind: str, rule: Rule,
                 diameter: float) -> dict[str, Any]:
    scale = max(diameter, 1e-300)
    if kind == "detail":
        why = (f"{group.name} holds only if {test.outside:.1%} of the surface, up to {test.depth / scale:.1%} "
               f"of the diameter deep, is a detail")
        spread = test.mean - test.median
        if test.outside <= rule.firm_area and test.depth <= rule.firm_depth and spread > rule.firm_excess:
            why += f" and deviations spread {spread / scale:.2%} of the diameter above the median are noise"
        elif test.evidence is not None and test.evidence.regions:
            why += f" (on one side of its axis: balance {test.evidence.balance:.2f})"
    elif kind == "under_claim" and test.passed:
        why = (f"{group.name} holds up to details ({test.outside:.1%} of the surface beyond the tolerance), "
               f"though a half-turn fits exactly: the details come in pairs")
    elif kind == "under_claim":
        why = (f"{group.name} misses the limits only by details all around its axis or cut in ({test.outside:.1%} "
               f"of the surface beyond the tolerance, balance {test.evidence.balance if test.evidence else 0.0:.2f})")
    else:
        why = (f"{group.name} misses the limits narrowly (margin {test.margin:.2f}, {test.outside:.1%} of the "
               f"surface beyond the tolerance)")
    return {"group": group.name, "order": group.order, "kind": kind, "margin": test.margin,
            "outside": test.outside, "mean": test.mean, "depth": test.depth, "reason": why,
            "symmetries": group.bop(frame.rotation, frame.centre)}


def noise_floor(tests: list[FoldTest], rule: Rule) -> float:
    """The median deviation a mesh's exact symmetries show (module text); 0 with fewer than two passing."""
    medians = sorted(t.median for t in tests if t.passed)
    if len(medians) < 2 or rule.noise > 0.0:  # a cloud measures its own floor
        return rule.noise
    return min(medians[0], thresholds.noise_floor_ratio * rule.distance)


def _explained(axis: AxisTest, rule: Rule) -> bool:
    """Is the axis an exact N ≥ 3-fold: structure that makes its continuous test fail (a rim's
    spokes, a polygon's edges)? An exact half-turn is not: a turned part's holes come in pairs."""
    return axis.kind == "discrete" and (axis.fold or 0) >= 3 and any(
        t.passed and t.fold == axis.fold and t.exact <= rule.exact_area for t in axis.folds)


def _paired(group: SymmetryGroup) -> list[FoldTest]:
    """Continuous tests that passed firmly on an axis reported as an exact half-turn instead
    (:func:`~.rule.prefer_subgroup`): a turned part whose holes come in pairs."""
    return [t for axis in group.axes if axis.kind == "discrete" and axis.fold == 2 for t in axis.folds
            if t.fold is None and t.passed and t.firm]


def _under_claims(group: SymmetryGroup, rule: Rule) -> list[FoldTest]:
    """Continuous tests that missed by details all around the axis, on axes no exact fold explains."""
    return [t for axis in group.axes if not _explained(axis, rule) for t in axis.folds
            if t.fold is None and not t.passed and t.margin <= 0.0 and t.evidence is not None
            and t.evidence.detail_like() and t.depth <= rule.depth_limit]


class _Offer:
    """The alternatives of one model, each group once, larger than the reported one, nearest first."""

    def __init__(self, reported: SymmetryGroup, rule: Rule, diameter: float) -> None:
        self.reported, self.rule, self.diameter = reported, rule, diameter
        self.entries: list[tuple[tuple[int, int], dict[str, Any]]] = []

    def add(self, group: SymmetryGroup, frame: Frame, test: FoldTest, kind: str) -> None:
        names = {self.reported.name, *(e["group"] for _, e in self.entries)}
        if group.name in names or _size(group) <= _size(self.reported) or \
                not can_contain(group.name, self.reported.name):
            return
        self.entries.append((_size(group), _alternative(group, frame, test, kind, self.rule, self.diameter)))

    def chain(self) -> list[dict[str, Any]]:
        return [e for _, e in sorted(self.entries, key=lambda item: item[0])]


def _steps(folds: set[int | None]) -> list[int | None]:
    """The folds whose judgement calls make a group of their own between the conservative and the
    standard one: each, less an N-fold (N ≥ 3, on the main axis) that divides a larger one judged
    too or that the continuous symmetry judged too contains (a scanned tube offers ``C_inf``, not
    ``C6``, ``C8`` and ``C24`` besides); none when one fold is all there is."""
    finite = {f for f in folds if f is not None}
    steps = [f for f in folds if f is None or f == 2
             or (None not in folds and not any(m > f and m % f == 0 for m in finite))]
    return sorted(steps, key=lambda f: np.inf if f is None else f) if len(folds) > 1 else []


def decide(run: Run, rule: Rule, diameter: float) -> tuple[SymmetryGroup, Frame]:
    """The group to report for one model, flagged and with alternatives where a call was close.

    ``run`` detects with a given rule; ``rule`` is the standard one.
    """
    standard, standard_frame = run(rule)
    tests = [t for axis in standard.axes for t in axis.folds]
    rule = rule.with_noise(noise_floor(tests, rule))
    judged = [t for t in tests if t.passed and not t.firm and not rule.firm_test(t)]
    group, frame = standard, standard_frame
    if judged:
        conservative, conservative_frame = run(rule.conservative())
        if conservative.name != standard.name:  # else the standard run's axes and tests stand
            group, frame = conservative, conservative_frame
    offer = _Offer(group, rule, diameter)
    if group.name != standard.name:
        for fold in _steps({t.fold for t in judged}):
            between, between_frame = run(rule.conservative(frozenset({fold})))
            offer.add(between, between_frame, min((t for t in judged if t.fold == fold), key=lambda t: t.margin),
                      "detail")
        offer.add(standard, standard_frame, min(judged, key=lambda t: t.margin), "detail")
    close = [t for t in tests if not t.passed and t.margin > -thresholds.close_margin]
    if close:
        relaxed, relaxed_frame = run(rule.relaxed())
        offer.add(relaxed, relaxed_frame, max(close, key=lambda t: t.margin), "near_miss")
    for test in _under_claims(standard, rule):
        larger, larger_frame = run(rule.widened(test).largest())
        offer.add(larger, larger_frame, test, "under_claim")
    paired = _paired(standard)
    if paired:
        larger, larger_frame = run(rule.largest())
        offer.add(larger, larger_frame, max(paired, key=lambda t: t.margin), "under_claim")
    offered = offer.chain()
    if offered:
        reason = f"{offered[0]['reason']}; {group.name} is reported until a person decides"
    else:
        reason = ("no close call: every symmetry accepted holds with small details only, every one rejected "
                  "misses clearly")
    return replace(group, review=bool(offered), alternatives=offered, reason=reason), frame
