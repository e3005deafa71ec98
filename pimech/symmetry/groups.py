"""Rotation-group algebra: building, closing and naming proper rotation groups.

Each family is one entry of :data:`FAMILIES` (its name pattern, order,
standard generators, subgroups and naming rule); :data:`GROUP_TYPES`, the
names and the orders all come from it. Group names: ``C1`` (none), ``C<n>`` (n-fold
about one axis), ``D<n>`` (n-fold main axis plus n perpendicular 2-fold axes;
``D2`` is a box), ``C_inf`` (continuous about one axis: a cone), ``D_inf``
(continuous plus a perpendicular flip: a cylinder), ``T``, ``O``, ``I`` (the
rotation groups of the tetrahedron, cube and icosahedron) and ``SO3`` (a
sphere). A group is stored as its finite part (identity first) and its
continuous axes: ``G = {D R(a, θ)}``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError
from ..rotations import axis_angle, nearest_rotation, rotation_angle, rotation_axis
from ..thresholds import thresholds


@dataclass(frozen=True)
class GroupFamily:
    """One family of rotation groups: how it is named, how big it is, how it is built.

    ``pattern`` is the name (``<n>``: a whole number ≥ 2); ``order(n)`` its
    number of rotations (``None``: infinite); ``standard(n)`` its finite part
    and continuous axes in the standard orientation; ``parts`` (polyhedral
    groups) the types of its proper subgroups; ``folds`` (polyhedral groups)
    the naming rule: how many of its elements have which fold.
    """

    pattern: str
    meaning: str
    order: Callable[[int | None], int | None]
    standard: Callable[[int | None], tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]]
    parts: frozenset[str] = frozenset()
    folds: tuple[int, int] | None = None


_X, _Y, _Z = np.eye(3)
_D111 = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
_GOLDEN = (1 + np.sqrt(5)) / 2


def _closed(*generators: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    group = close_group(list(generators), limit=MAX_POLYHEDRAL_ORDER)
    assert group is not None
    return group, []


#: Every group family, in the order people read them. The standard orientation:
#: main axis ``z``, 2-fold flip ``x``; ``T``/``O`` with 2-/4-fold axes on ``x, y, z``;
#: ``I`` with a 2-fold axis on ``z``.
FAMILIES: dict[str, GroupFamily] = {f.pattern: f for f in (
    GroupFamily("C1", "no symmetry", lambda n: 1, lambda n: ([np.eye(3)], [])),
    GroupFamily("C<n>", "n-fold rotation about one axis", lambda n: n, lambda n: (cyclic(_Z, int(n or 1)), [])),
    GroupFamily("D<n>", "n-fold main axis and n perpendicular 2-fold axes (D2: a box)", lambda n: 2 * int(n or 0),
                lambda n: (dihedral(_Z, int(n or 2), _X), [])),
    GroupFamily("C_inf", "continuous rotation about one axis (a cone)", lambda n: None,
                lambda n: ([np.eye(3)], [_Z])),
    GroupFamily("D_inf", "continuous rotation and a perpendicular 2-fold flip (a cylinder)", lambda n: None,
                lambda n: ([np.eye(3), axis_angle(_X, np.pi)], [_Z])),
    GroupFamily("T", "rotations of the tetrahedron (12)", lambda n: 12,
                lambda n: _closed(axis_angle(_D111, 2 * np.pi / 3), axis_angle(_Z, np.pi)),
                frozenset({"C2", "C3", "D2"}), (3, 8)),
    GroupFamily("O", "rotations of the cube and octahedron (24)", lambda n: 24,
                lambda n: _closed(axis_angle(_Z, np.pi / 2), axis_angle(_D111, 2 * np.pi / 3)),
                frozenset({"C2", "C3", "C4", "D2", "D3", "D4", "T"}), (4, 6)),
    GroupFamily("I", "rotations of the icosahedron and dodecahedron (60)", lambda n: 60,
                lambda n: _closed(axis_angle(np.array([0.0, 1.0, _GOLDEN]) / np.hypot(1.0, _GOLDEN), 2 * np.pi / 5),
                                  axis_angle(_D111, 2 * np.pi / 3)),
                frozenset({"C2", "C3", "C5", "D2", "D3", "D5", "T"}), (5, 12)),
    GroupFamily("SO3", "every rotation (a sphere)", lambda n: None, lambda n: ([np.eye(3)], [_X, _Y, _Z])),
)}
#: Every group family with its meaning (``<n>``: a whole number ≥ 2).
GROUP_TYPES: dict[str, str] = {f.pattern: f.meaning for f in FAMILIES.values()}
_NAME = re.compile(r"^(C|D)(\d+)$")
#: The largest finite rotation group that is not cyclic or dihedral: I, 60 elements.
MAX_POLYHEDRAL_ORDER = 60

Rotations = list[NDArray[np.float64]]


def family_of(name: str) -> tuple[GroupFamily, int | None]:
    """``"D6" -> (D<n>, 6)``, ``"C_inf" -> (C_inf, None)``; an unknown name is an error."""
    m = _NAME.match(name)
    if name in FAMILIES and "<" not in name:
        return FAMILIES[name], None
    if m and int(m.group(2)) >= 2:
        return FAMILIES[f"{m.group(1)}<n>"], int(m.group(2))
    raise OptionError("group", f"unknown group {name!r}; use one of {', '.join(GROUP_TYPES)}")


def parse_group(name: str) -> tuple[str, int | None]:
    """``"D6" -> ("D", 6)``, ``"C1" -> ("C", 1)``, ``"C_inf" -> ("C_inf", None)``."""
    family, n = family_of(name)
    if name == "C1":
        return "C", 1
    return (family.pattern[0], n) if n is not None else (name, None)


def group_order(name: str) -> int | None:
    """Number of rotations of a finite group, ``None`` for an infinite one."""
    family, n = family_of(name)
    return family.order(n)


def can_contain(group: str, part: str) -> bool:
    """Can a group of type ``group`` contain one of type ``part`` (by type alone)?

    Where a detector's answer is not a subgroup of an annotation, it claims a
    symmetry that is not there: an over-claim (``C4`` over ``C2`` is not one,
    ``D4`` over ``C4`` is).
    """
    g, n = parse_group(group)
    p, m = parse_group(part)
    if part == "C1" or group == part or group == "SO3":
        return True
    if g in ("C", "D") and p in ("C", "D"):
        assert n is not None and m is not None
        if p == "C":
            return n % m == 0 or (g == "D" and m == 2)
        return g == "D" and n % m == 0
    if g in ("C_inf", "D_inf"):
        return p == "C" or (g == "D_inf" and p in ("D", "C_inf"))
    return part in family_of(group)[0].parts


def cyclic(axis: NDArray[np.float64], n: int) -> Rotations:
    """``C_n`` about ``axis``: rotations by ``2πk/n``, identity first."""
    return list(axis_angle(np.asarray(axis, dtype=np.float64), 2 * np.pi * np.arange(n) / n))


def dihedral(axis: NDArray[np.float64], n: int, flip: NDArray[np.float64]) -> Rotations:
    """``D_n``: ``C_n`` about ``axis`` and the n half-turns about ``flip`` turned by ``πj/n``."""
    axis = np.asarray(axis, dtype=np.float64)
    flips = [axis_angle(axis_angle(axis, np.pi * j / n) @ flip, np.pi) for j in range(n)]
    return cyclic(axis, n) + flips


def close_group(generators: Rotations, limit: int = 60, atol: float | None = None) -> Rotations | None:
    """The finite group generated by ``generators``, identity first; ``None``
    if it has more than ``limit`` elements (the generators are not exact).

    Two products count as one element when no entry differs by ``atol``
    (``thresholds.group_atol``): distinct elements of any finite group up to
    60 elements differ by far more, while axes estimated on real geometry are
    off by ~1e-3. Products are re-orthonormalised as they are formed.
    """
    atol = thresholds.group_atol if atol is None else atol
    gens = [nearest_rotation(np.asarray(g, dtype=np.float64)) for g in generators]
    elements = np.eye(3)[None]
    queue = [np.eye(3)]
    while queue:
        x = queue.pop()
        for g in gens:
            y = nearest_rotation(g @ x)
            if np.abs(elements - y).max(axis=(1, 2)).min() < atol:
                continue
            elements = np.concatenate([elements, y[None]])
            if elements.shape[0] > limit:
                return None
            queue.append(y)
    return list(elements)


def element_folds(discrete: Rotations) -> NDArray[np.int64]:
    """The fold of each rotation after the first (the identity): ``2π / angle``, rounded.

    The identity is skipped by place: one made of products is off by ~1e-8
    rad, which no angle test tells from a rotation.
    """
    angles = rotation_angle(np.array(discrete[1:])) if len(discrete) > 1 else np.zeros(0)
    return np.round(2 * np.pi / np.maximum(angles, 1e-9)).astype(np.int64)


def element_axes(discrete: Rotations) -> list[tuple[NDArray[np.float64], int]]:
    """The axes of a finite group's rotations, each once (either sign), with its fold:
    the highest of its elements' (the generator's, ``n`` for ``C_n``)."""
    lines: list[tuple[NDArray[np.float64], int]] = []
    for element, fold in zip(discrete[1:], element_folds(discrete).tolist(), strict=True):
        axis = rotation_axis(element)
        for i, (other, f) in enumerate(lines):
            if abs(float(axis @ other)) > 1 - 1e-6:
                lines[i] = (other, max(f, fold))
                break
        else:
            lines.append((axis, fold))
    return lines


def name_of(discrete: Rotations, continuous_axes: list[NDArray[np.float64]] | None = None) -> str:
    """The name of the group ``discrete ⋉ continuous_axes``.

    Polyhedral groups are told by how many elements have each fold, not by
    their axes: elements closed from measured generators are off by ~1e-3,
    too much to merge their axes, never enough to change a fold.
    """
    if continuous_axes:
        if len(continuous_axes) >= 2:
            return "SO3"
        return "D_inf" if len(discrete) > 1 else "C_inf"
    order = len(discrete)
    if order == 1:
        return "C1"
    axes = [rotation_axis(e) for e in discrete[1:]]
    if all(abs(float(a @ axes[0])) > 1 - 1e-6 for a in axes):
        return f"C{order}"
    folds = element_folds(discrete)
    for family in FAMILIES.values():
        if family.folds is not None and order == family.order(None):
            fold, count = family.folds
            if (folds == fold).sum() >= count:
                return family.pattern
    return f"D{order // 2}"


def standard_group(name: str) -> tuple[Rotations, list[NDArray[np.float64]]]:
    """A group by name in the standard orientation of its family (:data:`FAMILIES`)."""
    family, n = family_of(name)
    return family.standard(n)
