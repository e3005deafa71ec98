"""A group given by a person (:class:`~pimech.symmetry.given.GivenSymmetries`) on its model.

The given elements are checked against the model (every axis near it, one
fixed point), closed into a group and named, framed exactly as a detected
group is (:func:`pimech.symmetry.detect.frame_group`), and each element is
measured with the rule: ``symmetry.given`` in the report says how well it
holds.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError
from ..frame import Frame, FrameSelector
from ..geometry import Geometry
from ..rotations import axis_angle, rotation_axis
from ..thresholds import thresholds
from .detect import Problem, frame_group
from .given import GivenSymmetries
from .groups import close_group, name_of
from .lines import Line
from .oracle import SurfaceOracle
from .result import SymmetryGroup
from .rule import Rule


def _check_near(transforms: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]], centroid: NDArray[np.float64],
                diameter: float) -> None:
    """Refuse a given axis that passes farther than ``given_max_offset`` diameters from the centroid."""
    limit = thresholds.given_max_offset * diameter
    distances = []
    for r, t in transforms:
        # The point of the transform's axis nearest the centroid (minimum-norm least squares).
        local = t - (np.eye(3) - r) @ centroid
        if np.allclose(r, np.eye(3), atol=thresholds.given_closure_atol):
            distances.append(float(np.linalg.norm(local)))  # a pure translation moves every point by |t|
        else:
            distances.append(float(np.linalg.norm(np.linalg.lstsq(np.eye(3) - r, local, rcond=1e-10)[0])))
    distances += [float(np.linalg.norm((np.eye(3) - np.outer(a, a)) @ (o - centroid))) for a, o in conts]
    names = [f"symmetries_discrete[{k}]" for k in range(len(transforms))]
    names += [f"symmetries_continuous[{k}]" for k in range(len(conts))]
    for name, far in zip(names, distances, strict=True):
        if not far <= limit:
            raise OptionError(f"symmetries: {name}", f"its axis passes {far:.3g} from the model's centroid, more "
                                                     f"than {thresholds.given_max_offset:g} diameter "
                                                     f"({limit:.3g}): wrong units or frame?")


def _fixed_point(transforms: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                 conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]], centroid: NDArray[np.float64],
                 diameter: float) -> NDArray[np.float64]:
    """The point fixed by every given element nearest the centroid, relative to it.

    ``(I − R) p = t`` for every transform, ``p`` on every continuous axis:
    least squares in ``p − c``, minimum norm.
    """
    rows, rhs = [], []
    for r, t in transforms:
        rows.append(np.eye(3) - r)
        rhs.append(t - (np.eye(3) - r) @ centroid)
    for a, o in conts:
        proj = np.eye(3) - np.outer(a, a)
        rows.append(proj)
        rhs.append(proj @ (o - centroid))
    if not rows:
        return np.zeros(3)
    a_mat, b_vec = np.concatenate(rows), np.concatenate(rhs)
    delta = np.asarray(np.linalg.lstsq(a_mat, b_vec, rcond=1e-10)[0], dtype=np.float64)
    residual = float(np.abs(a_mat @ delta - b_vec).max())
    if residual > thresholds.given_fixed_point * diameter:
        raise OptionError("symmetries", f"the given transforms share no fixed point (off by {residual:.3g}, "
                                        f"more than {thresholds.given_fixed_point:g} of the diameter)")
    return delta


def _closed_group(rotations: list[NDArray[np.float64]], conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]]
                  ) -> tuple[str, list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """``(name, elements, continuous axes)`` of the group the given elements generate."""
    if len(conts) >= 2 and any(abs(float(conts[0][0] @ a)) < 1 - 1e-6 for a, _ in conts[1:]):
        return "SO3", [np.eye(3)], [np.eye(3)[i] for i in range(3)]
    if conts:
        axis = conts[0][0]
        # With a continuous axis only a flip of the axis adds anything (D_inf).
        flips = [r for r in rotations if float((r @ axis) @ axis) < -0.5]
        elements = [np.eye(3)] + ([axis_angle(rotation_axis(flips[0]), np.pi)] if flips else [])
        return name_of(elements, [axis]), elements, [axis]
    closed = close_group(rotations, limit=thresholds.given_max_order, atol=thresholds.given_closure_atol)
    if closed is None:
        raise OptionError("symmetries", f"the given rotations generate more than {thresholds.given_max_order} "
                                        "elements: they do not form a finite group")
    return name_of(closed, []), closed, []


def _measured(oracle: SurfaceOracle, rule: Rule, transforms: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
              conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]], centroid: NDArray[np.float64]
              ) -> list[dict[str, Any]]:
    """How well each given element holds on the model (the rule's statistics and margin)."""
    measured = []
    for k, (r, t) in enumerate(transforms):
        # x ↦ R x + t (local) is R about its fixed point; measure it as given.
        local = t + r @ centroid - centroid
        fixed = np.asarray(np.linalg.lstsq(np.eye(3) - r, local, rcond=1e-10)[0], dtype=np.float64)
        stats = rule.statistics(oracle.deviations(r[None], fixed[None], "fine"))
        margin = float(rule.margin(stats)[0])
        measured.append({"element": f"symmetries_discrete[{k}]", "mean": float(stats.mean[0]),
                         "outside": float(stats.outside[0]), "margin": margin, "holds": margin > 0})
    for k, (a, o) in enumerate(conts):
        rot, cen = Line(a, o - centroid).rotations(np.radians(np.array(thresholds.generic_angles_deg)))
        stats = rule.statistics(oracle.deviations(rot, cen, "fine"))
        margins = rule.margin(stats)
        worst = int(np.argmin(margins))
        measured.append({"element": f"symmetries_continuous[{k}]", "mean": float(stats.mean[worst]),
                         "outside": float(stats.outside[worst]), "margin": float(margins[worst]),
                         "holds": bool(margins.min() > 0)})
    return measured


def apply_given(geometry: Geometry, frame: Frame, selector: FrameSelector, diameter: float,
                given: GivenSymmetries, tolerance: float, detail_area: float, convention: str = "geometry"
                ) -> tuple[SymmetryGroup, Frame]:
    """The given group in the PA frame that follows it, with each element measured.

    ``tolerance``, ``detail_area`` and ``convention`` are the rule's
    (:mod:`pimech.symmetry.rule`, :mod:`pimech.symmetry.colour`) that each
    element is measured with; they do not change the group.
    """
    problem = Problem.create(geometry, frame, selector, diameter, tolerance, convention=convention)
    rule = problem.rule(detail_area)
    centroid = frame.centroid
    transforms = given.transforms()
    conts = [(np.asarray(a, dtype=np.float64), np.asarray(o, dtype=np.float64)) for a, o in given.continuous]
    _check_near(transforms, conts, centroid, diameter)
    origin = _fixed_point(transforms, conts, centroid, diameter)  # local, like the detector's lines
    name, elements, axes = _closed_group([r for r, _ in transforms], conts)
    group, new_frame = frame_group(problem, rule, name, elements, axes, origin)
    measured = _measured(problem.oracle, rule, transforms, conts, centroid)
    return replace(group, source="given", given=measured, reason="given by a person",
                   convention=problem.convention), new_frame
