"""What symmetry analysis reports: the group, and the evidence per tested axis.

All directions and matrices are in the PA frame. Every element of the group is
a pure rotation about the PA origin (the group's fixed point, see
:mod:`pimech.symmetry.detect`), so a symmetric pose is ``(R_pa S, t_pa)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .evidence import Evidence
from .groups import Rotations


@dataclass(frozen=True)
class FoldTest:
    """The decision for one rotation about one axis.

    ``fold`` is N for the rotation by 360°/N, ``None`` for the worst of the
    generic angles that test a continuous symmetry. ``mean`` and ``outside``
    are the decision statistics (model units, and the fraction of the surface
    beyond the tolerance), ``exact`` the fraction beyond a quarter of it,
    ``median`` the median deviation and ``depth`` the deviation at the
    ``depth_quantile`` (model units); ``margin`` > 0 means within the limits,
    and how far from them. ``firm``: the details, if any, are small on every
    count (:meth:`pimech.symmetry.rule.Rule.firm`), or — for a continuous
    symmetry — they go all around the axis (``evidence``,
    :mod:`pimech.symmetry.evidence`); a passed test that is not firm is a
    judgement call. ``evidence`` is measured where the statistics alone
    leave the call open (a continuous test that holds up to details, or
    misses its limits by details only).
    """

    fold: int | None
    angle_deg: float
    mean: float
    outside: float
    exact: float
    margin: float
    passed: bool
    median: float = 0.0
    depth: float = 0.0
    firm: bool = True
    evidence: Evidence | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "fold": self.fold, "angle_deg": self.angle_deg, "mean": self.mean, "outside": self.outside,
            "exact": self.exact, "median": self.median, "depth": self.depth, "margin": self.margin,
            "passed": self.passed, "firm": self.firm}
        if self.evidence is not None:
            out["evidence"] = self.evidence.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FoldTest:
        evidence = Evidence.from_dict(d["evidence"]) if d.get("evidence") else None
        return cls(d["fold"], d["angle_deg"], d["mean"], d["outside"], d["exact"], d["margin"], d["passed"],
                   d.get("median", 0.0), d.get("depth", 0.0), d.get("firm", True), evidence)


@dataclass(frozen=True)
class AxisTest:
    """What the test of one axis found.

    Attributes
    ----------
    axis : (3,) float
        Unit direction (PA frame).
    point : (3,) float
        A point of the axis line (PA frame); the origin for accepted axes.
    kind : {"continuous", "discrete", "none"}
    fold : int or None
        N of a discrete axis, ``None`` otherwise.
    profile : dict
        ``angles_deg``, ``chamfer`` (the paper's bidirectional Chamfer
        distance), ``mean`` and ``outside`` per angle, on the coarse sampling.
    folds : list of FoldTest
        The fine decisions taken about this axis.
    """

    axis: NDArray[np.float64]
    point: NDArray[np.float64]
    kind: str
    fold: int | None
    profile: dict[str, list[float]] = field(default_factory=dict)
    folds: list[FoldTest] = field(default_factory=list)

    @property
    def margin(self) -> float | None:
        """The margin of the decision that made this axis what it is."""
        if not self.folds:
            return None
        if self.kind == "none":
            return max(t.margin for t in self.folds)
        chosen = [t for t in self.folds if t.passed and t.fold == self.fold]
        return min(t.margin for t in chosen) if chosen else None

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis.tolist(), "point": self.point.tolist(), "type": self.kind,
                "fold": self.fold, "margin": self.margin, "profile": self.profile,
                "decisions": [t.to_dict() for t in self.folds]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AxisTest:
        return cls(np.asarray(d["axis"], float), np.asarray(d.get("point", [0.0, 0.0, 0.0]), float),
                   d["type"], d["fold"], d.get("profile", {}),
                   [FoldTest.from_dict(t) for t in d.get("decisions", [])])

    def moved(self, change: NDArray[np.float64], shift: NDArray[np.float64]) -> AxisTest:
        """In another frame: ``x_new = changeᵀ (x_old − shift)``."""
        return replace(self, axis=change.T @ self.axis, point=change.T @ (self.point - shift))


@dataclass(frozen=True)
class SymmetryGroup:
    """A proper rotation group in the PA frame, with how it was found.

    Attributes
    ----------
    name : str
        See :data:`pimech.symmetry.groups.GROUP_TYPES`.
    discrete : list of (3, 3)
        The finite part, identity first.
    continuous_axes : list of (3,)
        None, one (``C_inf``/``D_inf``) or three (``SO3``).
    axes : list of AxisTest
        Every tested axis, accepted or not.
    tolerance : float
        The symmetry tolerance in model units.
    rule : dict
        The decision rule in model units (see :class:`pimech.symmetry.rule.Rule`).
    source : {"detected", "given"}
    given : list of dict
        For a given set: per element, its measured deviation.
    review : bool
        A decision that changes the group was a close call: a person should
        look (:mod:`pimech.symmetry.review`). The group is the conservative one.
    alternatives : list of dict
        The other groups to consider, nearest first: ``group``, ``order``,
        ``kind`` (``"detail"``: holds only if the deviations are details;
        ``"near_miss"``: misses the limits narrowly), ``margin``,
        ``outside``, ``mean``, ``depth``, ``reason`` and ``symmetries`` (its
        BOP entry in the model frame, ready to be given back).
    reason : str
        One sentence on the decision.
    convention : {"appearance", "geometry"}
        Whether the decision saw colour (:mod:`pimech.symmetry.colour`).
    """

    name: str
    discrete: Rotations
    continuous_axes: list[NDArray[np.float64]]
    axes: list[AxisTest] = field(default_factory=list)
    tolerance: float = 0.0
    rule: dict[str, float] = field(default_factory=dict)
    source: str = "detected"
    given: list[dict[str, Any]] = field(default_factory=list)
    review: bool = False
    alternatives: list[dict[str, Any]] = field(default_factory=list)
    reason: str = ""
    convention: str = "geometry"

    @property
    def order(self) -> int | None:
        return None if self.continuous_axes else len(self.discrete)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "group": self.name,
            "order": self.order,
            "convention": self.convention,
            "source": self.source,
            "review": self.review,
            "alternatives": self.alternatives,
            "reason": self.reason,
            "discrete": [s.tolist() for s in self.discrete],
            "continuous_axes": [a.tolist() for a in self.continuous_axes],
            "tolerance": self.tolerance,
            "rule": self.rule,
            "axes": [a.to_dict() for a in self.axes],
        }
        if self.given:
            out["given"] = self.given
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SymmetryGroup:
        return cls(d["group"], [np.asarray(s, float) for s in d["discrete"]],
                   [np.asarray(a, float) for a in d["continuous_axes"]],
                   [AxisTest.from_dict(a) for a in d.get("axes", [])], float(d.get("tolerance", 0.0)),
                   dict(d.get("rule", {})), d.get("source", "detected"), list(d.get("given", [])),
                   bool(d.get("review", False)), list(d.get("alternatives", [])), str(d.get("reason", "")),
                   str(d.get("convention", "geometry")))

    def bop(self, rotation: NDArray[np.float64], origin: NDArray[np.float64]) -> dict[str, Any]:
        """BOP ``models_info.json`` symmetries, model frame: ``x ↦ R_s x + o`` with
        ``R_s = V S Vᵀ`` and ``o = c − R_s c`` (``c`` the PA origin)."""
        discrete = []
        for s in self.discrete[1:]:
            r_s = rotation @ s @ rotation.T
            m = np.eye(4)
            m[:3, :3] = r_s
            m[:3, 3] = origin - r_s @ origin
            discrete.append([float(x) for x in m.reshape(16)])
        continuous = [{"axis": (rotation @ a).tolist(), "offset": origin.tolist()}
                      for a in self.continuous_axes]
        return {"symmetries_discrete": discrete, "symmetries_continuous": continuous}

    def in_frame(self, change: NDArray[np.float64], shift: NDArray[np.float64] | None = None) -> SymmetryGroup:
        """The same group in another PA frame, ``x_old = shift + change @ x_new``."""
        shift = np.zeros(3) if shift is None else shift
        ct = change.T
        return replace(self, discrete=[ct @ s @ change for s in self.discrete],
                       continuous_axes=[ct @ a for a in self.continuous_axes],
                       axes=[a.moved(change, shift) for a in self.axes])
