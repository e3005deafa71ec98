"""Close calls: the conservative group, the alternatives a person should
consider, and one sentence that says why.

Detection runs once with the standard rule (:mod:`pimech.symmetry.rule`).
Two kinds of its decisions are close calls:

* a symmetry that passes only up to details that are not small on every
  count (passed, not firm): detection runs again with the strict rule, and
  the *conservative* group it finds is reported — the largest group that
  holds without calling anything a detail — with the standard group offered;
* a symmetry rejected by less than ``thresholds.close_margin``: detection
  runs again with limits widened by that much, and the group it finds is
  offered.

A model with anything offered is flagged for review (``symmetry.review``);
canonical labels built on the reported group never merge poses that a
person would tell apart. Accepting an alternative is an override with its
BOP symmetries (:mod:`pimech.symmetry.given`). Models without close calls
pay for one run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from ..thresholds import thresholds
from .result import FoldTest, SymmetryGroup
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
    else:
        why = (f"{group.name} misses the limits narrowly (margin {test.margin:.2f}, {test.outside:.1%} of the "
               f"surface beyond the tolerance)")
    return {"group": group.name, "order": group.order, "kind": kind, "margin": test.margin,
            "outside": test.outside, "mean": test.mean, "depth": test.depth, "reason": why,
            "symmetries": group.bop(frame.rotation, frame.centre)}


def decide(run: Run, rule: Rule, diameter: float) -> tuple[SymmetryGroup, Frame]:
    """The group to report for one model, flagged and with alternatives where a call was close.

    ``run`` detects with a given rule; ``rule`` is the standard one.
    """
    group, frame = run(rule)
    tests = [t for axis in group.axes for t in axis.folds]
    judged = [t for t in tests if t.passed and not t.firm]
    close = [t for t in tests if not t.passed and t.margin > -thresholds.close_margin]
    offered: list[dict[str, Any]] = []
    if judged:
        conservative, conservative_frame = run(rule.conservative())
        if conservative.name != group.name:
            offered.append(_alternative(group, frame, min(judged, key=lambda t: t.margin), "detail", rule,
                                        diameter))
            group, frame = conservative, conservative_frame
    if close:
        relaxed, relaxed_frame = run(rule.relaxed())
        if _size(relaxed) > _size(group) and relaxed.name not in {group.name, *(a["group"] for a in offered)}:
            offered.append(_alternative(relaxed, relaxed_frame, max(close, key=lambda t: t.margin), "near_miss",
                                        rule, diameter))
    if offered:
        reason = f"{offered[0]['reason']}; {group.name} is reported until a person decides"
    else:
        reason = ("no close call: every symmetry accepted holds with small details only, every one rejected "
                  "misses clearly")
    return replace(group, review=bool(offered), alternatives=offered, reason=reason), frame
