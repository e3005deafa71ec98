"""The validated geometry every analysis starts from."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .appearance import Appearance
from .errors import GeometryError
from .normalize import Normalization, drop_degenerate, drop_duplicates, orient, weld
from .thresholds import thresholds

#: Refuse models beyond these counts: they would not fit the memory budget.
MAX_VERTICES = 50_000_000
#: The fewest points that bound a solid (a tetrahedron).
MIN_POINTS = 4
MAX_FACES = 50_000_000
#: The corner order of a face that :func:`pimech.normalize.orient` turned outwards.
_FLIPPED = np.array([0, 2, 1])


@dataclass(frozen=True)
class Geometry:
    """A triangle mesh or a point cloud, validated.

    Attributes
    ----------
    vertices : (n, 3) float64
        Mesh vertices referenced by at least one face, or the cloud's points.
    faces : (m, 3) int64 or None
        Triangles (``None`` for a point cloud); zero-area faces removed.
    source : str
        The file name or ``<array>``, used in every message.
    normalization : Normalization
        What clean-up changed: welded vertices, degenerate and duplicate faces
        dropped, orientation flipped (see :mod:`pimech.normalize`).
    unreferenced_vertices : int
        Vertices no face used, removed during validation.
    appearance : Appearance or None
        The colour on the faces (corner data, in the order of ``faces``), or
        of each point of a cloud, where the model carries any
        (:mod:`pimech.appearance`).
    appearance_problem : str or None
        Why colour the file refers to could not be read (a missing texture).
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64] | None
    source: str = "<array>"
    normalization: Normalization = field(default_factory=Normalization)
    unreferenced_vertices: int = 0
    input_vertices: NDArray[np.float64] | None = field(default=None, repr=False)
    appearance: Appearance | None = field(default=None, repr=False)
    appearance_problem: str | None = None

    @property
    def kind(self) -> str:
        return "point_cloud" if self.faces is None else "mesh"

    @cached_property
    def face_areas(self) -> NDArray[np.float64]:
        """``(m,)`` triangle areas (computed once, used by every mass model)."""
        assert self.faces is not None
        v, f = self.vertices, self.faces
        a = v[f[:, 0]]
        return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a), axis=1)

    @property
    def dropped_faces(self) -> int:
        """Faces removed by clean-up (degenerate or duplicate)."""
        return self.normalization.degenerate_faces + self.normalization.duplicate_faces

    @property
    def all_vertices(self) -> NDArray[np.float64]:
        """Every vertex of the file, referenced or not (the paper's point set)."""
        return self.vertices if self.input_vertices is None else self.input_vertices


def _used_vertices(faces: NDArray[np.int64], count: int) -> NDArray[np.int64]:
    mask = np.zeros(count, dtype=bool)
    mask[faces.ravel()] = True  # O(n), unlike np.unique's sort
    return np.flatnonzero(mask)


def _check_points(points: NDArray[np.float64], source: str) -> None:
    if points.shape[0] < MIN_POINTS:
        raise GeometryError(source, f"has {points.shape[0]} points, at least {MIN_POINTS} are needed")
    if points.shape[0] > MAX_VERTICES:
        raise GeometryError(source, f"has {points.shape[0]} points, more than {MAX_VERTICES}")
    if not np.isfinite(points).all():
        bad = int(np.argwhere(~np.isfinite(points))[0, 0])
        raise GeometryError(source, f"point {bad} has a non-finite coordinate")
    biggest = float(np.abs(points).max())
    if biggest > thresholds.max_coordinate:
        raise GeometryError(
            source, f"a coordinate of magnitude {biggest:.3g} exceeds {thresholds.max_coordinate:.0e}"
        )
    centred = points - points.mean(axis=0)
    # Singular values of a subsample are enough to detect flatness; the full
    # SVD of millions of points would dominate the load time.
    step = max(1, points.shape[0] // 200_000)
    sv = np.linalg.svd(centred[::step], compute_uv=False)
    if sv[0] <= thresholds.flatness * max(biggest, 1e-300) * np.sqrt(centred[::step].shape[0]):
        raise GeometryError(source, "all points coincide")
    if sv[1] <= thresholds.flatness * sv[0]:
        raise GeometryError(source, "all points are collinear")
    if sv[2] <= thresholds.flatness * sv[0]:
        raise GeometryError(source, "all points are coplanar")


def as_real_array(values: object, source: str, what: str) -> NDArray[Any]:
    """``values`` as float64, refusing anything but real numbers.

    numpy would turn ``"1.5"``, ``True`` or a ``timedelta64`` into a number
    without a word; a coordinate or a pose entry must be one already.
    """
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise GeometryError(source, f"{what} are not an array of numbers ({str(exc)[:80]})") from None
    if raw.dtype.kind not in "iuf":
        kind = {"b": "booleans", "U": "strings", "S": "strings", "O": "not all numbers",
                "m": "time spans", "M": "dates", "c": "complex numbers"}.get(raw.dtype.kind, str(raw.dtype))
        raise GeometryError(source, f"{what} must be real numbers, got {kind}")
    return raw


def _checked_faces(faces: object, v: NDArray[np.float64], source: str) -> NDArray[np.int64]:
    """``(m, 3)`` int64 triangles, each index within ``v``, and ``v`` finite."""
    f_raw = as_real_array(faces, source, "face indices")
    if f_raw.ndim != 2 or f_raw.shape[1] != 3:
        raise GeometryError(source, f"faces have shape {f_raw.shape}, expected (m, 3) triangles")
    if f_raw.shape[0] > MAX_FACES:
        raise GeometryError(source, f"has {f_raw.shape[0]} faces, more than {MAX_FACES}")
    if f_raw.dtype.kind == "f" and (not np.all(np.isfinite(f_raw)) or np.any(f_raw != np.round(f_raw))):
        raise GeometryError(source, "face indices are not integers")
    f = f_raw.astype(np.int64)
    bad = np.flatnonzero((f < 0).any(axis=1) | (f >= v.shape[0]).any(axis=1))
    if bad.size:
        i = int(bad[0])
        raise GeometryError(source, f"face {i} has vertex index {f[i].tolist()} out of range "
                                    f"0..{v.shape[0] - 1} ({bad.size} such faces)")
    if not np.isfinite(v).all():
        badv = int(np.argwhere(~np.isfinite(v))[0, 0])
        raise GeometryError(source, f"vertex {badv} has a non-finite coordinate")
    return f


def make_geometry(
    vertices: object,
    faces: object | None = None,
    source: str = "<array>",
    appearance: Appearance | None = None,
    appearance_problem: str | None = None,
) -> Geometry:
    """Validate raw arrays and build a :class:`Geometry`.

    Parameters
    ----------
    vertices : (n, 3) array_like
        Coordinates in model units.
    faces : (m, 3) array_like of int, optional
        Triangle vertex indices; ``None`` or empty for a point cloud.
    source : str
        Name used in error messages.
    appearance : Appearance, optional
        Colour as corner data of ``faces`` (it follows them through clean-up), or for a point
        cloud one colour per point (:func:`pimech.appearance.from_point_colours`).
    appearance_problem : str, optional
        Why the colour the file refers to is missing.

    Raises
    ------
    GeometryError
        With a message naming ``source`` and the problem.
    """
    v = as_real_array(vertices, source, "coordinates").astype(np.float64, copy=False)
    if v.ndim != 2 or v.shape[1] != 3:
        raise GeometryError(source, f"coordinates have shape {v.shape}, expected (n, 3)")
    if faces is None or np.size(faces) == 0:  # type: ignore[arg-type]
        _check_points(v, source)
        if appearance is not None and appearance.faces != v.shape[0]:
            raise GeometryError(source, f"has colour for {appearance.faces} points, not its {v.shape[0]}")
        return Geometry(np.ascontiguousarray(v), None, source, appearance=appearance,
                        appearance_problem=appearance_problem)
    f = _checked_faces(faces, v, source)
    if appearance is not None and appearance.faces != f.shape[0]:
        raise GeometryError(source, f"has colour for {appearance.faces} faces, not its {f.shape[0]}")
    return _cleaned_mesh(v, f, source, appearance, appearance_problem)


def _cleaned_mesh(v: NDArray[np.float64], f: NDArray[np.int64], source: str, appearance: Appearance | None,
                  appearance_problem: str | None) -> Geometry:
    """The mesh welded, its degenerate and duplicate faces dropped, turned outwards and compacted,
    its colour following its faces (:mod:`pimech.normalize`)."""
    kept_faces = np.arange(f.shape[0])
    used = _used_vertices(f, v.shape[0])
    _check_points(v[used], source)
    extent = float(np.linalg.norm(v[used].max(axis=0) - v[used].min(axis=0)))
    # Weld first (an STL soup repeats every corner), so that degenerate and
    # duplicate faces are found by index, then orient a closed mesh outwards.
    kept, representative = weld(v, extent)
    welded = int(v.shape[0] - kept.size)
    v = v[kept]
    f = representative[f]
    good = drop_degenerate(v, f, extent)
    degenerate = int(f.shape[0] - good.sum())
    f, kept_faces = f[good], kept_faces[good]
    if f.shape[0] == 0:
        raise GeometryError(source, "every face has zero area")
    unique = drop_duplicates(f)
    duplicates = int(f.shape[0] - unique.sum())
    f, kept_faces = f[unique], kept_faces[unique]
    f, flipped = orient(v, f)
    used = _used_vertices(f, v.shape[0])
    remap = np.full(v.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    compact_v = np.ascontiguousarray(v[used])
    _check_points(compact_v, source)
    return Geometry(
        compact_v,
        np.ascontiguousarray(remap[f]),
        source,
        normalization=Normalization(welded, degenerate, duplicates, flipped),
        unreferenced_vertices=int(v.shape[0] - used.size),
        input_vertices=None if used.size == v.shape[0] else np.ascontiguousarray(v),
        appearance=None if appearance is None else appearance.take(kept_faces, _FLIPPED if flipped else None),
        appearance_problem=appearance_problem,
    )
