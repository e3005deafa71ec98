"""Automatic detection of an object's rotational symmetry group.

The paper rotates the model about each principal axis on a 5° grid and
compares it with itself by a Chamfer distance. pimech keeps that test and
fixes where it falls short:

* every N-fold candidate is tested at exactly 360°/N (N ≤ ``max_fold``), so
  5-, 7-, 11-fold objects are found; the 5° grid gives the profile and the
  continuous-symmetry test;
* when the main axis is at least 3-fold the other two principal axes are not
  fixed by inertia, so the perpendicular plane is searched for 2-fold axes
  (dihedral groups), and the PA frame's in-plane axes are put on them;
* isotropic inertia (cube, tetrahedron, icosahedron, sphere, a cylinder of the
  right height) is handled by testing the critical directions of the shape's
  spherical mass profile — every rotation axis of a polyhedral group is one —
  and closing the group;
* decisions compare deviations with the sampling floor and with the diameter
  (see :mod:`pimech.deviation` and ``Tolerance.symmetry``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .deviation import Deviation, DeviationOracle
from .frame import Frame, FrameSelector, fibonacci_sphere, frame_about_axis, perpendicular_basis
from .geometry import Geometry
from .rotations import axis_angle, close_group, rotation_angle, rotation_axis
from .tolerance import Tolerance, tol

#: Prefilter on the coarse sampling: a candidate must be within this factor
#: of the thresholds to be measured on the fine sampling.
COARSE_SLACK = 2.0
#: Axis refinement moves an axis by at most this much (5°).
MAX_REFINE_RAD = np.radians(5.0)


@dataclass
class AxisTest:
    """What the test of one axis found (PA frame)."""

    axis: NDArray[np.float64]
    type: str  # "continuous" | "discrete" | "none"
    fold: int | None
    angles_deg: list[float]
    chamfer: list[float]

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis.tolist(), "type": self.type, "fold": self.fold,
                "profile": {"angles_deg": self.angles_deg, "chamfer": self.chamfer}}


@dataclass
class SymmetryGroup:
    """A proper rotation group in the PA frame."""

    name: str
    discrete: list[NDArray[np.float64]]
    continuous_axes: list[NDArray[np.float64]]
    axes: list[AxisTest] = field(default_factory=list)
    tolerance: float = 0.0

    @property
    def order(self) -> int | None:
        return None if self.continuous_axes else len(self.discrete)

    def to_dict(self) -> dict[str, Any]:
        return {
            "group": self.name,
            "order": self.order,
            "discrete": [s.tolist() for s in self.discrete],
            "continuous_axes": [a.tolist() for a in self.continuous_axes],
            "axes": [a.to_dict() for a in self.axes],
            "tolerance": self.tolerance,
        }

    def bop(self, rotation: NDArray[np.float64], centroid: NDArray[np.float64]) -> dict[str, Any]:
        """BOP ``models_info.json`` symmetries, model frame: ``x ↦ R_s x + o``."""
        discrete = []
        for s in self.discrete[1:]:
            r_s = rotation @ s @ rotation.T
            m = np.eye(4)
            m[:3, :3] = r_s
            m[:3, 3] = centroid - r_s @ centroid
            discrete.append([float(x) for x in m.reshape(16)])
        continuous = [{"axis": (rotation @ a).tolist(), "offset": centroid.tolist()}
                      for a in self.continuous_axes]
        return {"symmetries_discrete": discrete, "symmetries_continuous": continuous}

    def in_frame(self, change: NDArray[np.float64]) -> SymmetryGroup:
        """The same group in another PA frame, ``x_old = change @ x_new``."""
        ct = change.T
        return SymmetryGroup(
            self.name,
            [ct @ s @ change for s in self.discrete],
            [ct @ a for a in self.continuous_axes],
            [AxisTest(ct @ a.axis, a.type, a.fold, a.angles_deg, a.chamfer) for a in self.axes],
            self.tolerance,
        )


def cyclic(axis: NDArray[np.float64], n: int) -> list[NDArray[np.float64]]:
    return [axis_angle(axis, 2 * np.pi * k / n) for k in range(n)]


def dihedral(axis: NDArray[np.float64], n: int, flip: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    flips = [axis_angle(axis_angle(axis, np.pi * j / n) @ flip, np.pi) for j in range(n)]
    return cyclic(axis, n) + flips


class Detector:
    """Symmetry tests of one shape (PA frame of ``frame``)."""

    def __init__(self, geometry: Geometry, frame: Frame, diameter: float,
                 tolerance: float, angle_step_deg: float, max_fold: int,
                 tolerances: Tolerance = tol) -> None:
        self.oracle = DeviationOracle(geometry, frame.centroid, frame.rotation,
                                      floor_cap=tolerance * diameter)
        self.limit_high = tolerance * diameter
        # The floor of a noisy cloud is only estimated; a quarter of it is
        # allowed on top of the mean tolerance (meshes have no floor).
        self.limit_mean = (tolerance * tolerances.symmetry_mean_ratio * diameter
                           + 0.25 * self.oracle.floor_mean)
        self.step = angle_step_deg
        self.max_fold = max_fold

    def _ok(self, dev: Deviation, slack: float = 1.0) -> NDArray[np.bool_]:
        return (dev.high <= slack * self.limit_high) & (dev.mean <= slack * self.limit_mean)

    def passes(self, rotations: NDArray[np.float64]) -> tuple[NDArray[np.bool_], Deviation]:
        """Which rotations are symmetries: coarse prefilter, then the fine test."""
        rot = np.asarray(rotations).reshape(-1, 3, 3)
        coarse = self.oracle.measure(rot, coarse=True)
        ok = self._ok(coarse, COARSE_SLACK)
        if ok.any():
            fine = self.oracle.measure(rot[ok])
            ok[np.flatnonzero(ok)] = self._ok(fine)
        return ok, coarse

    def refine_axis(self, axis: NDArray[np.float64], angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """Move ``axis`` to minimise the coarse mean deviation of its rotations.

        A compass search in the tangent plane (four directions per step, one
        batched query), halving the step when nothing improves: the axis of an
        estimated frame (noisy clouds) or of a profile peak (polyhedra) lands
        on the geometric symmetry axis.
        """
        p, q = perpendicular_basis(axis)

        def cost(dirs: NDArray[np.float64]) -> NDArray[np.float64]:
            rots = np.stack([axis_angle(d, angles_rad) for d in dirs]).reshape(-1, 3, 3)
            dev = self.oracle.measure(rots, coarse=True, exact=True)
            return dev.mean.reshape(len(dirs), -1).sum(axis=1)

        best, best_cost = axis, float(cost(axis[None])[0])
        step = 0.02
        while step > 1e-7:
            trial = np.stack([best + step * p, best - step * p, best + step * q, best - step * q])
            trial /= np.linalg.norm(trial, axis=1, keepdims=True)
            c = cost(trial)
            # Stay near the start: the search refines this axis, it must not
            # wander off to another symmetry axis.
            c[trial @ axis < np.cos(MAX_REFINE_RAD)] = np.inf
            i = int(np.argmin(c))
            if c[i] < best_cost:
                best, best_cost = trial[i], float(c[i])
                p, q = perpendicular_basis(best)
            else:
                step *= 0.5
        return best

    def test_axis(self, axis: NDArray[np.float64], max_fold: int | None = None,
                  refine: bool = False) -> AxisTest:
        if refine:
            folds = np.arange(2, (max_fold or self.max_fold) + 1)
            score = self.oracle.measure(axis_angle(axis, 2 * np.pi / folds), coarse=True).mean
            n = int(folds[int(np.argmin(score))])
            axis = self.refine_axis(axis, np.array([2 * np.pi / n]))
        grid = np.arange(self.step, 360.0 - 1e-9, self.step)
        folds = np.arange(2, (max_fold or self.max_fold) + 1)
        exact = 360.0 / folds
        angles = np.concatenate([grid, exact])
        rotations = axis_angle(axis, np.radians(angles))
        coarse = self.oracle.measure(rotations, coarse=True)
        ok = self._ok(coarse, COARSE_SLACK)
        # The fine sampling is spent only on candidates: the exact 360°/N
        # angles that passed, and, if the whole grid passed (a continuous
        # symmetry?), eight grid angles spread over the turn.
        fine = np.zeros_like(ok)
        continuous_candidate = bool(ok.all())
        if continuous_candidate:
            fine[np.linspace(0, grid.size - 1, 8).astype(int)] = True
        else:
            fine[grid.size:] = ok[grid.size:]
        if fine.any():
            measured = self.oracle.measure(rotations[fine])
            ok[np.flatnonzero(fine)] &= self._ok(measured)
        if continuous_candidate and not ok.all():  # not continuous after all: test the folds
            retry = np.zeros_like(ok)
            retry[grid.size:] = ok[grid.size:]
            ok[grid.size:] = False
            if retry.any():
                ok[np.flatnonzero(retry)] = self._ok(self.oracle.measure(rotations[retry]))
        grid_ok, exact_ok = ok[: grid.size], ok[grid.size:]
        order = np.argsort(angles, kind="stable")
        keep = np.r_[True, np.diff(angles[order]) > 1e-9]
        profile_angles = [float(a) for a in angles[order][keep]]
        profile = [float(c) for c in coarse.chamfer[order][keep]]
        if grid_ok.all() and exact_ok.all():
            return AxisTest(axis, "continuous", None, profile_angles, profile)
        passing = folds[exact_ok]
        # An angle near a symmetry angle passes too (a 12-gon rotated by
        # 360°/13 is off by 2.3° only), so an N-fold candidate must pass at
        # every multiple k·360°/N: the error of a wrong N grows with k.
        for n in sorted(passing, reverse=True):
            multiples = np.arange(2, n // 2 + 1) * 360.0 / n
            if multiples.size == 0 or self.passes(axis_angle(axis, np.radians(multiples)))[0].all():
                return AxisTest(axis, "discrete", int(n), profile_angles, profile)
        return AxisTest(axis, "none", 1, profile_angles, profile)

    def find_flip(self, axis: NDArray[np.float64], fold: int | None) -> NDArray[np.float64] | None:
        """A 2-fold axis perpendicular to ``axis`` (for C_n → D_n), refined."""
        p, q = perpendicular_basis(axis)
        span = np.pi if fold is None else np.pi / fold
        if fold is None:  # continuous: any perpendicular direction will do
            ok, _ = self.passes(axis_angle(p, np.pi)[None])
            return p if ok[0] else None
        count = 36
        theta = np.arange(count) * span / count

        def flips(t: NDArray[np.float64]) -> NDArray[np.float64]:
            dirs = np.cos(t)[:, None] * p + np.sin(t)[:, None] * q
            return np.stack([axis_angle(d, np.pi) for d in dirs])

        score = self.oracle.measure(flips(theta), coarse=True, exact=True).mean
        best: NDArray[np.float64] | None = None
        for i in np.argsort(score)[:3]:
            lo, hi = theta[i] - span / count, theta[i] + span / count
            golden = (np.sqrt(5) - 1) / 2
            for _ in range(48):  # golden-section search on the mean deviation (to ~1e-10 rad)
                a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
                fa, fb = self.oracle.measure(flips(np.array([a, b])), coarse=True, exact=True).mean
                if fa <= fb:
                    hi = b
                else:
                    lo = a
            t = 0.5 * (lo + hi)
            ok, _ = self.passes(flips(np.array([t])))
            if ok[0]:
                best = np.cos(t) * p + np.sin(t) * q
                break
        return best


def _critical_directions(selector: FrameSelector, starts: int = 240) -> NDArray[np.float64]:
    """Critical points of the spherical mass profile (Newton on the sphere).

    Every rotation axis of a finite group of symmetries is a critical point of
    any invariant function on the sphere: the gradient there would have to be
    invariant under the rotation, hence zero.
    """
    from .frame import SPHERE_KAPPA as kappa

    n = fibonacci_sphere(starts)
    step = max(1, selector.dirs.shape[0] // 2500)
    x, w = selector.dirs[::step], selector.omega[::step]
    for _ in range(25):
        e = np.exp(kappa * (n @ x.T - 1.0)) * w  # (s, m)
        g = kappa * e @ x  # Euclidean gradient (s, 3)
        h = kappa * kappa * np.einsum("sm,mi,mj->sij", e, x, x)
        gn = np.einsum("si,si->s", g, n)
        proj = np.eye(3) - n[:, :, None] * n[:, None, :]
        hess = proj @ h @ proj - gn[:, None, None] * proj + n[:, :, None] * n[:, None, :]
        grad_t = g - gn[:, None] * n
        step = np.linalg.solve(hess, -grad_t[:, :, None])[:, :, 0]
        step -= np.einsum("si,si->s", step, n)[:, None] * n
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        step = step * np.minimum(1.0, 0.2 / np.maximum(norm, 1e-300))
        n = n + step
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    unique: list[NDArray[np.float64]] = []
    for d in n:
        if all(abs(float(d @ u)) < 1 - 1e-6 for u in unique):
            unique.append(d)
    return np.array(unique)


def _name_finite(elements: list[NDArray[np.float64]]) -> str:
    order = len(elements)
    if order == 1:
        return "C1"
    axes = [rotation_axis(e) for e in elements[1:]]
    if all(abs(float(a @ axes[0])) > 1 - 1e-6 for a in axes):
        return f"C{order}"
    angles = rotation_angle(np.array(elements[1:]))
    folds = np.round(2 * np.pi / np.maximum(angles, 1e-9)).astype(int)
    if order == 12 and (folds == 3).sum() == 8:
        return "T"
    if order == 24 and (folds == 4).sum() >= 6:
        return "O"
    if order == 60:
        return "I"
    return f"D{order // 2}"


def _group_from_axes(detector: Detector, candidates: NDArray[np.float64]) -> tuple[
        list[NDArray[np.float64]], list[NDArray[np.float64]], list[AxisTest]]:
    # Polyhedral groups have only 2-, 3-, 4- and 5-fold axes.
    tests = [detector.test_axis(a, max_fold=5, refine=True) for a in candidates]
    continuous = [t.axis for t in tests if t.type == "continuous"]
    generators = [axis_angle(t.axis, 2 * np.pi / t.fold) for t in tests
                  if t.type == "discrete" and t.fold]
    return generators, continuous, [t for t in tests if t.type != "none"]


def detect(geometry: Geometry, frame: Frame, selector: FrameSelector, diameter: float,
           tolerance: float, angle_step_deg: float = 5.0, max_fold: int = 24,
           tolerances: Tolerance = tol) -> tuple[SymmetryGroup, Frame]:
    """Detect the symmetry group; return it with the (possibly refined) frame.

    The frame changes only inside what inertia leaves undetermined: in-plane
    axes are put on a 2-fold axis of a dihedral group, and isotropic frames on
    the group's axes.
    """
    det = Detector(geometry, frame, diameter, tolerance, angle_step_deg, max_fold, tolerances)
    limit = tolerance * diameter
    if frame.degeneracy == "isotropic":
        return _detect_isotropic(det, frame, selector, limit)
    group, new_frame = _detect_axial(det, frame, selector, limit)
    if max(frame.eigen_gaps) < NEAR_ISOTROPIC and (group.order or np.inf) < 12:
        # Nearly equal moments (a scanned cube: noise splits them by ~1%) leave
        # the eigenvectors arbitrary; the polyhedral search may find more.
        wider, wider_frame = _detect_isotropic(det, frame, selector, limit)
        if (wider.order or np.inf) > (group.order or np.inf):
            return wider, wider_frame
    return group, new_frame


#: Largest eigen-gap for which a shape is also searched as if isotropic.
NEAR_ISOTROPIC = 0.05


def _detect_isotropic(det: Detector, frame: Frame, selector: FrameSelector,
                      limit: float) -> tuple[SymmetryGroup, Frame]:
    eye = np.eye(3)
    v = frame.rotation
    rng = np.random.default_rng(7)
    from scipy.spatial.transform import Rotation

    probes = Rotation.random(3, random_state=rng).as_matrix()
    if det.passes(probes)[0].all():
        axes_tests = [det.test_axis(eye[i]) for i in range(3)]
        return SymmetryGroup("SO3", [eye], [eye[0], eye[1], eye[2]], axes_tests, limit), frame
    candidates = _critical_directions(selector)
    candidates = candidates @ v  # model-frame directions into the PA frame
    generators, continuous, tests = _group_from_axes(det, candidates)
    if continuous:
        u = continuous[0]
        flip = det.find_flip(u, None)
        group = SymmetryGroup("D_inf" if flip is not None else "C_inf",
                              [eye] if flip is None else [eye, axis_angle(flip, np.pi)],
                              [u], tests, limit)
        return _reframe_axial(group, u, flip, frame, selector, None)
    elements = [eye]
    for g in generators:  # a generator that does not close (noise) is left out
        if np.abs(np.array(elements) - g).max(axis=(1, 2)).min() < 0.05:
            continue
        grown = close_group([*elements[1:], g], limit=60)
        if grown is not None:
            elements = grown
    name = _name_finite(elements)
    group = SymmetryGroup(name, elements, [], tests, limit)
    return _reframe_polyhedral(group, frame, selector)



def _detect_axial(det: Detector, frame: Frame, selector: FrameSelector,
                  limit: float) -> tuple[SymmetryGroup, Frame]:
    eye = np.eye(3)
    # A cloud's principal axes carry its noise: refine them on the geometry.
    tests = [det.test_axis(eye[i], refine=not det.oracle.is_mesh) for i in range(3)]
    rank = [np.inf if t.type == "continuous" else float(t.fold or 1) for t in tests]
    main = int(np.argmax(rank))
    main_test = tests[main]
    if rank[main] >= 3:
        u = main_test.axis
        fold = main_test.fold if main_test.type == "discrete" else None
        flip = det.find_flip(u, fold)
        if fold is None:
            discrete = [eye] if flip is None else [eye, axis_angle(flip, np.pi)]
            group = SymmetryGroup("D_inf" if flip is not None else "C_inf", discrete, [u], tests, limit)
        elif flip is None:
            group = SymmetryGroup(f"C{fold}", cyclic(u, fold), [], tests, limit)
        else:
            group = SymmetryGroup(f"D{fold}", dihedral(u, fold, flip), [], tests, limit)
        if main in (0, 2) and flip is not None and fold is not None:
            return _reframe_axial(group, u, flip, frame, selector, main, fold)
        if main in (0, 2) and abs(float(u[main])) < 1 - 1e-12:
            # A cloud's axis was refined off its noisy eigenvector: the PA frame
            # follows it, in-plane axes from the angular profile as for inertia.
            v = frame.rotation
            directions = selector.plane_directions(v @ u)
            cands = [frame_about_axis(sign * (v @ u), a, main)
                     for sign in (1.0, -1.0) for a in directions]
            new = selector.best(cands)
            return group.in_frame(v.T @ new), _with_rotation(frame, new)
        return group, frame
    twofold = [i for i in range(3) if rank[i] == 2]
    if len(twofold) >= 2:
        a, b = tests[twofold[0]].axis, tests[twofold[1]].axis
        third = np.cross(a, b) / np.linalg.norm(np.cross(a, b))
        elements = [eye] + [axis_angle(x, np.pi) for x in (a, b, third)]
        return SymmetryGroup("D2", elements, [], tests, limit), frame
    if len(twofold) == 1:
        return SymmetryGroup("C2", cyclic(tests[twofold[0]].axis, 2), [], tests, limit), frame
    return SymmetryGroup("C1", [eye], [], tests, limit), frame


def _with_rotation(frame: Frame, rotation: NDArray[np.float64]) -> Frame:
    return Frame(frame.centroid, rotation, frame.moments, frame.eigen_gaps, frame.degeneracy,
                 frame.unique_axis)


def _reframe_axial(group: SymmetryGroup, u: NDArray[np.float64], flip: NDArray[np.float64] | None,
                   frame: Frame, selector: FrameSelector, column: int | None,
                   fold: int | None = None) -> tuple[SymmetryGroup, Frame]:
    """Put the in-plane axis on a 2-fold axis (chosen by the frame signature)."""
    v = frame.rotation
    col = 2 if column is None else column
    if flip is None:
        if column is None:  # isotropic C_inf: the axis in column 2, in-plane from the profile
            cands = [frame_about_axis(v @ u, a, 2) for a in selector.plane_directions(v @ u)]
            new = selector.best(cands)
            return group.in_frame(v.T @ new), _with_rotation(frame, new)
        return group, frame
    flips = [axis_angle(u, np.pi * j / (fold or 1)) @ flip for j in range(fold or 1)]
    cands = [frame_about_axis(s * (v @ u), t * (v @ a), col)
             for a in flips for s in (1.0, -1.0) for t in (1.0, -1.0)]
    new = selector.best(cands)
    return group.in_frame(v.T @ new), _with_rotation(frame, new)


def _reframe_polyhedral(group: SymmetryGroup, frame: Frame,
                        selector: FrameSelector) -> tuple[SymmetryGroup, Frame]:
    """Isotropic finite groups: axes on an orthogonal triple of highest-fold axes."""
    v = frame.rotation
    elems = group.discrete[1:]
    if not elems:
        return group, frame
    angles = rotation_angle(np.array(elems))
    axes = np.array([rotation_axis(e) for e in elems])
    folds = np.round(2 * np.pi / np.maximum(angles, 1e-9)).astype(int)
    # Per axis line: its largest fold.
    lines: list[tuple[NDArray[np.float64], int]] = []
    for a, f in zip(axes, folds, strict=True):
        for i, (b, g) in enumerate(lines):
            if abs(float(a @ b)) > 1 - 1e-6:
                lines[i] = (b, max(g, int(f)))
                break
        else:
            lines.append((a, int(f)))
    even = [(a, f) for a, f in lines if f % 2 == 0]
    best_score = -1
    triples: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
    for i in range(len(even)):
        for j in range(i + 1, len(even)):
            if abs(float(even[i][0] @ even[j][0])) > 1e-6:
                continue
            third = np.cross(even[i][0], even[j][0])
            for a, f in even:
                if abs(float(a @ third)) > 1 - 1e-6:
                    score = even[i][1] + even[j][1] + f
                    if score > best_score:
                        best_score, triples = score, []
                    if score == best_score:
                        triples.append((even[i][0], even[j][0]))
    if not triples:
        return group, frame
    cands = []
    for a, b in triples:
        for x in (a, -a, b, -b):
            for y in (a, -a, b, -b):
                if abs(float(x @ y)) < 0.5:
                    cands.append(np.stack([v @ x, v @ y, v @ np.cross(x, y)], axis=1))
                    z = np.cross(x, y)
                    cands.append(np.stack([v @ z, v @ x, v @ y], axis=1))
    new = selector.best(cands)
    return group.in_frame(v.T @ new), _with_rotation(frame, new)
