"""Detecting an object's rotational symmetry group, and the frame that follows it.

1. The principal axes are tested for every fold and for continuity
   (:meth:`Search.axis`): an N ≥ 3-fold or continuous axis is always one.
2. A main axis of order ≥ 3 is searched for perpendicular 2-fold axes
   (``C_n → D_n``); otherwise 2-fold axes are also searched from the
   hypotheses of :mod:`~pimech.symmetry.candidates` (near-degenerate planes,
   face-normal clusters), and two perpendicular ones make ``D2``.
3. Isotropic and nearly isotropic shapes are searched along the critical
   directions of their spherical mass profile, and the group is closed
   (``T``, ``O``, ``I``), after testing for ``SO3``.

**The frame follows the symmetry.** Every axis is refined on the geometry,
in direction and position, so the PA frame's axes are put on the refined
symmetry axes (the main axis in the column of the principal axis nearest
to it, a 2-fold axis of a dihedral group as the next), and its origin is the
group's fixed point nearest the centroid: the projection of the centroid on
the axis of ``C_n``/``C_inf``, the axes' common point otherwise. Every
symmetry is then a pure rotation about the PA origin, canonical labels stay
rotations, and the BOP offsets are right for axes that miss the centroid.
Where inertia leaves a choice (signs, in-plane axes), the frame signature
of :mod:`pimech.frame` makes it, as for asymmetric shapes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import permutations
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..frame import Frame, FrameSelector, perpendicular_basis
from ..geometry import Geometry
from ..rotations import axis_angle, nearest_rotation, rotation_angle, rotation_axis
from ..thresholds import thresholds
from .candidates import critical_directions, twofold_candidates
from .groups import MAX_POLYHEDRAL_ORDER, close_group, cyclic, dihedral, element_axes, name_of
from .lines import Line
from .oracle import SurfaceOracle
from .result import AxisTest, SymmetryGroup
from .review import decide
from .rule import Rule
from .search import Search, Verdict


def _frame_with(columns: dict[int, NDArray[np.float64]]) -> NDArray[np.float64]:
    """A proper frame with two given (orthonormal) columns; the third completes it."""
    (i, a), (j, b) = sorted(columns.items())
    k = 3 - i - j
    out = np.zeros((3, 3))
    out[:, i], out[:, j] = a, b
    cyclic_order = (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1))
    out[:, k] = np.cross(a, b) if cyclic_order else np.cross(b, a)
    return out


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v)


def _common_point(lines: list[Line]) -> NDArray[np.float64]:
    """Least-squares point nearest to every line."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for line in lines:
        proj = np.eye(3) - np.outer(line.u, line.u)
        a += proj
        b += proj @ line.p
    point = np.asarray(np.linalg.lstsq(a, b, rcond=None)[0], dtype=np.float64)
    return point


@dataclass(frozen=True)
class Problem:
    """What every detection run on one model shares: the shape, its frame of
    inertia, its distance oracle and the search settings."""

    geometry: Geometry
    frame: Frame
    selector: FrameSelector
    diameter: float
    oracle: SurfaceOracle
    tolerance: float
    angle_step_deg: float
    max_fold: int

    @classmethod
    def create(cls, geometry: Geometry, frame: Frame, selector: FrameSelector, diameter: float, tolerance: float,
               angle_step_deg: float = 5.0, max_fold: int = 24, convention: str = "geometry") -> Problem:
        """The problem of one model; in the ``"appearance"`` convention its oracle sees colour."""
        colour = tolerance * diameter if convention == "appearance" else None
        return cls(geometry, frame, selector, diameter, SurfaceOracle(geometry, frame.centroid, colour), tolerance,
                   angle_step_deg, max_fold)

    @property
    def convention(self) -> str:
        return "geometry" if self.oracle.colour is None else "appearance"

    def geometric(self) -> Problem:
        """The same problem judged by shape alone (sharing the oracle's answered queries)."""
        return replace(self, oracle=self.oracle.geometric())

    def rule(self, detail_area: float) -> Rule:
        return Rule.for_model(self.tolerance, detail_area, self.diameter, self.oracle.floor)


class _Detection:
    def __init__(self, problem: Problem, rule: Rule) -> None:
        self.geometry, self.frame, self.selector = problem.geometry, problem.frame, problem.selector
        self.diameter, self.oracle, self.tolerance = problem.diameter, problem.oracle, problem.tolerance
        self.rule = rule
        angle_step_deg, max_fold = problem.angle_step_deg, problem.max_fold
        self.search = Search(self.oracle, self.rule, self.diameter, angle_step_deg, max_fold)
        self.v = self.frame.rotation
        self.zero = np.zeros(3)
        self.tests: list[Verdict] = []

    # --------------------------------------------------------------- helpers
    def _snap(self, verdict: Verdict) -> Verdict:
        """Use the exact principal axis through the centroid when the refined axis is it."""
        if verdict.kind == "none":
            return verdict
        line = verdict.line
        for i in range(3):
            e = self.v[:, i]
            if abs(float(e @ line.u)) > np.cos(thresholds.snap_angle) and \
                    np.linalg.norm(line.p - (line.p @ line.u) * line.u) < thresholds.snap_offset * self.diameter:
                verdict.line = Line(e * np.sign(float(e @ line.u)), self.zero)
        return verdict

    def _same(self, a: Line, b: Line) -> bool:
        return a.same_as(b, np.radians(thresholds.same_axis_deg), thresholds.same_axis_offset * self.diameter)

    def group(self, name: str, discrete: list[NDArray[np.float64]], axes: list[NDArray[np.float64]],
              rotation: NDArray[np.float64], origin_local: NDArray[np.float64]) -> tuple[SymmetryGroup, Frame]:
        """The group in the PA frame ``rotation`` with origin ``origin_local``, and that frame."""
        vt = rotation.T
        pa_tests = []
        for t in self.tests:
            if not t.profile:  # polyhedral and SO3 axes are decided without one: every axis shows its profile
                t.profile = self.search.profile(t.line)
            pa_tests.append(AxisTest(vt @ t.line.u, vt @ (t.line.p - origin_local), t.kind, t.fold,
                                     t.profile, t.tests))
        group = SymmetryGroup(name, [nearest_rotation(vt @ s @ rotation) for s in discrete],
                              [vt @ a for a in axes], pa_tests, self.rule.distance,
                              self.rule.to_dict(self.tolerance), "detected")
        return group, self.frame.with_axes(rotation, self.frame.centroid + origin_local)

    # ---------------------------------------------------------------- frames
    def _column_of(self, u: NDArray[np.float64]) -> int:
        """The column of the PA frame that the axis ``u`` takes: the principal axis nearest it, or,
        where inertia leaves that choice to the in-plane axes' arbitrary orientation (equal moments),
        the first of the equal columns (a copy moved in space must choose the same)."""
        unique = self.frame.unique_axis
        if self.frame.degeneracy == "isotropic":
            return 2
        if self.frame.degeneracy == "axial" and unique is not None:
            if abs(float(self.v[:, unique] @ u)) > np.cos(np.radians(thresholds.unique_axis_deg)):
                return unique
            if abs(float(self.v[:, unique] @ u)) < np.sin(np.radians(thresholds.unique_axis_deg)):
                return 1 if unique == 0 else 0
        return int(np.argmax(np.abs(self.v.T @ u)))

    def _axial_frame(self, u: NDArray[np.float64], fold: int | None, flip: NDArray[np.float64] | None
                     ) -> NDArray[np.float64]:
        col = self._column_of(u)
        cands = []
        if flip is not None:
            flips = [axis_angle(u, np.pi * j / (fold or 1)) @ flip for j in range(fold or 1)]
            for a in flips:
                for s in (1.0, -1.0):
                    for t in (1.0, -1.0):
                        cands.append(self._about(s * u, t * a, col))
        elif fold == 2:
            cands = self._c2_frames(u, col)
        else:
            for s in (1.0, -1.0):
                for a in self.selector.plane_directions(s * u):
                    cands.append(self._about(s * u, a, col))
        return self.selector.best(cands)

    @staticmethod
    def _about(u: NDArray[np.float64], a: NDArray[np.float64], col: int) -> NDArray[np.float64]:
        a = _unit(a - (a @ u) * u)
        return _frame_with({col: u, (col + 1) % 3: a})

    def _c2_frames(self, u: NDArray[np.float64], col: int) -> list[NDArray[np.float64]]:
        """In-plane axes of a 2-fold axis: the principal axes of the inertia across it."""
        p, q = perpendicular_basis(u)
        basis = np.stack([p, q], axis=1)
        tensor = self.frame.rotation @ np.diag(self.frame.moments) @ self.frame.rotation.T
        m2, e2 = np.linalg.eigh(basis.T @ tensor @ basis)
        if abs(float(m2[1] - m2[0])) < thresholds.eigen_gap * max(float(self.frame.moments[2]), 1e-300):
            return [self._about(s * u, a, col) for s in (1.0, -1.0) for a in self.selector.plane_directions(s * u)]
        low = basis @ e2[:, 0]  # smaller moment: the lower remaining column
        rest = [c for c in range(3) if c != col]
        out = []
        for s in (1.0, -1.0):
            for t in (1.0, -1.0):
                out.append(_frame_with({col: s * u, rest[0]: t * low}))
        return out

    # ------------------------------------------------------------ structures
    def axial(self, main: Verdict, flip: Verdict | None) -> tuple[SymmetryGroup, Frame]:
        u, fold = main.line.u, main.fold
        eye = np.eye(3)
        origin = flip.line.p if flip is not None else main.line.nearest_point(self.zero)
        flip_dir = None if flip is None else _unit(flip.line.u - (flip.line.u @ u) * u)
        rotation = self._axial_frame(u, fold, flip_dir)
        if main.kind == "continuous":
            discrete = [eye] if flip_dir is None else [eye, axis_angle(flip_dir, np.pi)]
            return self.group("D_inf" if flip_dir is not None else "C_inf", discrete, [u], rotation, origin)
        assert fold is not None
        if flip_dir is None:
            return self.group(f"C{fold}", cyclic(u, fold), [], rotation, origin)
        return self.group(f"D{fold}", dihedral(u, fold, flip_dir), [], rotation, origin)

    def twofold(self, axes: list[Verdict]) -> tuple[SymmetryGroup, Frame]:
        eye = np.eye(3)
        for i in range(len(axes)):
            for j in range(i + 1, len(axes)):
                a, b = axes[i].line, axes[j].line
                if abs(float(a.u @ b.u)) > np.sin(np.radians(thresholds.perpendicular_deg)):
                    continue
                origin = _common_point([a, b])
                third_dir = _unit(np.cross(a.u, b.u))
                third = Line(third_dir, origin)
                test, _ = self.search.decide(third, 2)
                if not test.passed:
                    continue
                self.tests.append(Verdict(third, "discrete", 2, False, [test], self.search.profile(third)))
                dirs = nearest_rotation(np.stack([a.u, b.u, third_dir], axis=1))
                return self.group("D2", [eye] + [axis_angle(dirs[:, k], np.pi) for k in range(3)], [],
                                  self._d2_frame(dirs), origin)
        best = max(axes, key=lambda t: min(x.margin for x in t.tests))
        return self.axial(best, None)

    def _d2_frame(self, dirs: NDArray[np.float64]) -> NDArray[np.float64]:
        closeness = np.abs(self.v.T @ dirs)  # rows: columns of V, cols: axes
        perm = max(permutations(range(3)), key=lambda p: sum(closeness[c, p[c]] for c in range(3)))
        base = dirs[:, list(perm)]
        if np.linalg.det(base) < 0:
            base[:, 2] = -base[:, 2]
        cands = [base * np.array(s, dtype=float) for s in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1))]
        return self.selector.best(cands)

    def polyhedral(self) -> tuple[SymmetryGroup, Frame] | None:
        """Finite groups of (nearly) isotropic shapes, or a continuous axis among the critical directions."""
        lines: list[Line] = []
        generators: list[NDArray[np.float64]] = []
        elements = [np.eye(3)]
        for d in critical_directions(self.selector):
            if any(abs(float(d @ line.u)) > np.cos(np.radians(thresholds.same_axis_deg)) for line in lines):
                continue
            verdict = self.search.axis(d, self.zero, max_fold=5, with_profile=False)
            if verdict.kind == "continuous":
                self.tests.append(verdict)
                flip = self.search.flips(verdict.line, None)
                if flip is not None:
                    self.tests.append(flip)
                return self.axial(verdict, flip)
            if verdict.kind != "discrete" or verdict.fold is None:
                continue
            self.tests.append(verdict)
            lines.append(verdict.line)
            g = axis_angle(verdict.line.u, 2 * np.pi / verdict.fold)
            if np.abs(np.array(elements) - g).max(axis=(1, 2)).min() < thresholds.group_atol:
                continue
            grown = close_group([*generators, g], limit=MAX_POLYHEDRAL_ORDER)
            if grown is not None:
                generators.append(g)
                elements = grown
            if len(elements) in (24, 60):  # O and I are maximal finite groups
                break
        if len(elements) < 12:
            return None
        origin = _common_point(lines)
        name = name_of(elements)
        return self.group(name, elements, [], self._polyhedral_frame(elements), origin)

    def _polyhedral_frame(self, elements: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        """Axes on an orthogonal triple of highest-fold (even) axes, chosen by the signature."""
        even = [(a, f) for a, f in element_axes(elements) if f % 2 == 0]
        best_score = -1
        triples: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        for i in range(len(even)):
            for j in range(i + 1, len(even)):
                if abs(float(even[i][0] @ even[j][0])) > 1e-3:
                    continue
                third = np.cross(even[i][0], even[j][0])
                for a, f in even:
                    if abs(float(a @ third)) > 1 - 1e-3:
                        score = even[i][1] + even[j][1] + f
                        if score > best_score:
                            best_score, triples = score, []
                        if score == best_score:
                            triples.append((even[i][0], even[j][0]))
        if not triples:
            return self.v
        cands = []
        for a, b in triples:
            for x in (a, -a, b, -b):
                for y in (a, -a, b, -b):
                    if abs(float(x @ y)) < 0.5:
                        z = np.cross(x, y)
                        cands.append(nearest_rotation(np.stack([x, y, z], axis=1)))
                        cands.append(nearest_rotation(np.stack([z, x, y], axis=1)))
        return self.selector.best(cands)

    def framed(self, name: str, elements: list[NDArray[np.float64]], axes: list[NDArray[np.float64]],
               origin: NDArray[np.float64]) -> tuple[SymmetryGroup, Frame]:
        """A known group (no axis tests) framed the way a detected one is."""
        self.tests = []
        if name in ("SO3", "C1"):
            return self.group(name, elements, axes if name == "SO3" else [], self.v, origin)
        if axes:
            main = Verdict(Line(axes[0], origin), "continuous", None)
            flip = None if len(elements) == 1 else Verdict(Line(rotation_axis(elements[1]), origin), "discrete", 2)
            return self.axial(main, flip)
        if name in ("T", "O", "I"):
            return self.group(name, elements, [], self._polyhedral_frame(elements), origin)
        if name == "D2":
            dirs = nearest_rotation(np.stack([rotation_axis(e) for e in elements[1:4]], axis=1))
            return self.group("D2", elements, [], self._d2_frame(dirs), origin)
        n = int(name[1:])
        angles = rotation_angle(np.array(elements[1:]))
        u = rotation_axis(elements[1 + int(np.argmin(np.abs(angles - 2 * np.pi / n)))])
        flip = None
        if name.startswith("D"):
            flip_el = next(e for e in elements[1:] if abs(float(rotation_axis(e) @ u)) < 1e-3)
            flip = Verdict(Line(rotation_axis(flip_el), origin), "discrete", 2)
        return self.axial(Verdict(Line(u, origin), "discrete", n), flip)

    def _colour_axes(self) -> list[NDArray[np.float64]]:
        """Where inertia leaves axes free (equal moments), the directions the colour singles out
        (:meth:`pimech.frame.FrameSelector.colour_axes`): a stripe on a cylinder's side, the red
        face of a cube; none in the geometry convention, nor where inertia fixes every axis firmly
        (a sampled cloud of a cube splits its equal moments by ~1/√n: loosely fixed axes)."""
        firm = self.frame.degeneracy == "none" and min(self.frame.eigen_gaps) >= thresholds.loose_axes_gap
        if self.oracle.colour is None or firm:
            return []
        same = np.cos(np.radians(thresholds.same_axis_deg))
        found: list[NDArray[np.float64]] = []
        for d in self.selector.colour_axes():
            if all(abs(float(d @ e)) < same for e in found):
                found.append(d)
        return found

    def _principal_axis(self, e: NDArray[np.float64], colour: list[NDArray[np.float64]]) -> Verdict:
        """The test of a principal axis; one the colour singles out too is tested along the colour's
        direction, pinned (its refinement by shape alone would turn it in the plane of equal moments),
        and taken off ``colour``."""
        same = np.cos(np.radians(thresholds.same_axis_deg))
        for k, d in enumerate(colour):
            if abs(float(d @ e)) >= same:
                del colour[k]
                return self.search.axis(d * np.sign(float(d @ e)), self.zero, pinned=True)
        return self._snap(self.search.axis(e, self.zero))

    # ------------------------------------------------------------------- run
    def run(self) -> tuple[SymmetryGroup, Frame]:
        eye = np.eye(3)
        near_isotropic = max(self.frame.eigen_gaps) < thresholds.near_isotropic
        if near_isotropic and self.search.everything():
            self.tests = [Verdict(Line(self.v[:, i], self.zero), "continuous", None) for i in range(3)]
            return self.group("SO3", [eye], [eye[0], eye[1], eye[2]], self.v, self.zero)
        if self.frame.degeneracy == "isotropic":
            found = self.polyhedral()
            if found is not None:
                return found
            self.tests = []
        colour = self._colour_axes()
        principal = [self._principal_axis(self.v[:, i], colour) for i in range(3)]
        principal += [self.search.axis(d, self.zero, pinned=True) for d in colour]
        self.tests = list(principal)
        main = max(principal, key=lambda t: t.rank)
        if main.rank >= 3:
            flip = self.search.flips(main.line, main.fold)
            if flip is not None:
                self.tests.append(flip)
            result = self.axial(main, flip)
        else:
            twofolds = [t for t in principal if t.kind == "discrete"]
            degenerate = min(self.frame.eigen_gaps) < thresholds.loose_axes_gap
            if not twofolds or degenerate:
                normals = None if self.oracle.is_mesh else self.oracle._normals
                tested = [t.line for t in principal]
                same = np.radians(thresholds.same_axis_deg)
                for d in twofold_candidates(self.geometry, self.frame, normals):
                    if any(abs(float(d @ t.u)) > np.cos(same) for t in tested[:3]):
                        continue
                    verdict = self.search.twofold(d, self.zero, tested, same)
                    if verdict is None or any(self._same(verdict.line, t.line) for t in twofolds):
                        continue
                    twofolds.append(verdict)
                    self.tests.append(verdict)
            result = self.twofold(twofolds) if twofolds else self.group("C1", [eye], [], self.v, self.zero)
        if near_isotropic and (result[0].order or np.inf) < 12:
            kept = self.tests
            self.tests = []
            wider = self.polyhedral()
            if wider is not None and (wider[0].order or np.inf) > (result[0].order or np.inf):
                return wider
            self.tests = kept
        return result


def frame_group(problem: Problem, rule: Rule, name: str, elements: list[NDArray[np.float64]],
                axes: list[NDArray[np.float64]], origin: NDArray[np.float64]) -> tuple[SymmetryGroup, Frame]:
    """A known group in the PA frame that follows it, as :func:`detect` frames a detected one.

    Parameters
    ----------
    name : str
        The group's name (:func:`pimech.symmetry.groups.name_of`).
    elements : list of (3, 3) float
        Its discrete rotations (identity first), about ``origin``, in the model's axes.
    axes : list of (3,) float
        Its continuous axes (one for ``C_inf``/``D_inf``, three for ``SO3``).
    origin : (3,) float
        Its fixed point relative to the centroid (the new PA origin).
    """
    return _Detection(problem, rule).framed(name, elements, axes, origin)


def _decided(problem: Problem, detail_area: float) -> tuple[SymmetryGroup, Frame]:
    group, frame = decide(lambda rule: _Detection(problem, rule).run(), problem.rule(detail_area), problem.diameter)
    colour = problem.oracle.colour
    rule = group.rule if colour is None else {**group.rule, **colour.to_dict()}
    return replace(group, convention=problem.convention, rule=rule), frame


def _geometry_alternative(shape: SymmetryGroup, frame: Frame) -> dict[str, Any]:
    """The group of the shape alone, offered where colour resolved some of it."""
    decisive = [t for a in shape.axes if a.kind != "none" for t in a.folds if t.passed and t.fold == a.fold]
    test = min(decisive, key=lambda t: t.margin) if decisive else None
    return {"group": shape.name, "order": shape.order, "kind": "geometry",
            "margin": None if test is None else test.margin, "outside": None if test is None else test.outside,
            "mean": None if test is None else test.mean, "depth": None if test is None else test.depth,
            "reason": f"{shape.name} as a shape alone (the geometry convention, for depth-only use): its colour "
                      f"tells the rotations apart that make it more than the group reported",
            "symmetries": shape.bop(frame.rotation, frame.centre)}


def detect(geometry: Geometry, frame: Frame, selector: FrameSelector, diameter: float, tolerance: float,
           detail_area: float, angle_step_deg: float = 5.0, max_fold: int = 24, convention: str = "geometry"
           ) -> tuple[SymmetryGroup, Frame]:
    """Detect the symmetry group; return it with the frame that follows it.

    ``frame`` is the principal frame of inertia; the returned frame has the
    same moments and centroid, its axes on the symmetry axes and its origin
    at the group's fixed point (see the module text). Where a decision that
    changes the group is a judgement call, the conservative group is
    returned, flagged for review with the alternatives
    (:func:`pimech.symmetry.review.decide`). In the ``"appearance"``
    convention a symmetry must keep the colour too (:mod:`.colour`); where
    the shape alone has a larger group, it is offered last, as an alternative
    of kind ``"geometry"`` that does not flag the model.
    """
    problem = Problem.create(geometry, frame, selector, diameter, tolerance, angle_step_deg, max_fold, convention)
    group, framed = _decided(problem, detail_area)
    if problem.convention == "appearance":
        shape, shape_frame = _decided(problem.geometric(), detail_area)
        if shape.name != group.name:
            group = replace(group, alternatives=[*group.alternatives,
                                                 _geometry_alternative(shape, shape_frame)])
    return group, framed

