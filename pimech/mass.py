"""Mass models and their inertia tensors (the ``inertia`` analysis option names one).

Four mass models:

``surface``
    Uniform surface density (mass = area), exact triangle integrals. The
    default for meshes: it does not depend on how the surface is tessellated.
``volume``
    Uniform solid density (mass = volume) of a closed, consistently oriented
    mesh, exact signed-tetrahedron integrals.
``vertices``
    A unit point mass on every vertex of the file: the paper's formula, kept to
    reproduce it. It moves when a face is subdivided.
``points``
    A unit point mass on every point of a cloud.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import GeometryError, OptionError
from .geometry import Geometry
from .normalize import edge_defects
from .option_table import MASS_MODELS
from .thresholds import thresholds


@dataclass(frozen=True)
class MassProperties:
    """Mass, centroid and inertia of one mass model.

    Attributes
    ----------
    mass : float
        Area, volume or number of points.
    centroid : (3,) float
        Centre of mass, model frame.
    tensor : (3, 3) float
        Inertia tensor about the centroid, ``Σ m (|r|² I − r rᵀ)``.
    """

    mass: float
    centroid: NDArray[np.float64]
    tensor: NDArray[np.float64]


def default_model(geometry: Geometry) -> str:
    return "points" if geometry.faces is None else "surface"


def check_model(geometry: Geometry, model: str) -> None:
    """Raise :class:`OptionError` unless ``model`` applies to ``geometry``."""
    if model not in MASS_MODELS:
        raise OptionError("inertia", f"unknown mass model {model!r}; use one of {MASS_MODELS}")
    if geometry.faces is None and model != "points":
        raise OptionError(
            "inertia", f"{geometry.source} is a point cloud: only 'points' applies, not {model!r}"
        )
    if geometry.faces is not None and model == "points":
        raise OptionError("inertia", f"{geometry.source} is a mesh: use surface, volume or vertices")


def mass_properties(geometry: Geometry, model: str | None = None) -> MassProperties:
    """Mass properties of ``geometry`` under ``model`` (see :data:`MASS_MODELS`)."""
    model = model or default_model(geometry)
    check_model(geometry, model)
    if model in ("points", "vertices"):
        return point_mass_properties(geometry.all_vertices)
    assert geometry.faces is not None
    if model == "surface":
        return surface_mass_properties(geometry.vertices, geometry.faces, geometry.face_areas)
    return volume_mass_properties(geometry.vertices, geometry.faces, geometry.source)


def _tensor(mass: float, first: NDArray[np.float64], second: NDArray[np.float64],
            origin: NDArray[np.float64]) -> MassProperties:
    """Assemble from moments about ``origin``: ``first = ∫x``, ``second = ∫x xᵀ``."""
    centroid_local = first / mass
    # Parallel-axis theorem: second moment about the centroid.
    covariance = second - mass * np.outer(centroid_local, centroid_local)
    covariance = 0.5 * (covariance + covariance.T)
    inertia = np.trace(covariance) * np.eye(3) - covariance
    return MassProperties(float(mass), origin + centroid_local, inertia)


def point_mass_properties(points: NDArray[np.float64]) -> MassProperties:
    """Unit point masses (the paper's ``Σ (|v−c|² I − (v−c)(v−c)ᵀ)``)."""
    origin = points.mean(axis=0)
    local = points - origin
    return _tensor(float(points.shape[0]), local.sum(axis=0), local.T @ local, origin)


def _corners(vertices: NDArray[np.float64], faces: NDArray[np.int64]):
    # Work relative to the vertex mean: a BOP model 1 km from its origin would
    # otherwise lose ~6 digits to cancellation in the parallel-axis step.
    origin = vertices.mean(axis=0)
    local = vertices - origin
    return origin, local[faces[:, 0]], local[faces[:, 1]], local[faces[:, 2]]


def _second_moment_sum(a, b, c, weight):
    """``Σ_f w_f [(a+b+c)(a+b+c)ᵀ + a aᵀ + b bᵀ + c cᵀ]`` without (m, 3, 3) temporaries."""
    s = a + b + c
    return (s * weight[:, None]).T @ s + (a * weight[:, None]).T @ a + (
        b * weight[:, None]).T @ b + (c * weight[:, None]).T @ c


def surface_mass_properties(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                            areas: NDArray[np.float64] | None = None) -> MassProperties:
    """Uniform unit surface density, exact.

    For a triangle (a, b, c) of area A: ``∫x dA = A (a+b+c)/3`` and
    ``∫x xᵀ dA = A/12 [(a+b+c)(a+b+c)ᵀ + a aᵀ + b bᵀ + c cᵀ]``.
    """
    origin, a, b, c = _corners(vertices, faces)
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1) if areas is None else areas
    mass = float(area.sum())
    first = (area[:, None] * (a + b + c)).sum(axis=0) / 3.0
    second = _second_moment_sum(a, b, c, area) / 12.0
    return _tensor(mass, first, second, origin)


def volume_mass_properties(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                           source: str = "<array>") -> MassProperties:
    """Uniform unit solid density of a closed mesh, exact.

    Each face spans a signed tetrahedron with the origin o=0 of volume
    ``V = a·(b×c)/6``; ``∫x dV = V (a+b+c)/4`` and
    ``∫x xᵀ dV = V/20 [(a+b+c)(a+b+c)ᵀ + a aᵀ + b bᵀ + c cᵀ]``.

    Raises
    ------
    GeometryError
        When the mesh is not closed and consistently oriented: its volume is
        then undefined, and no silent fallback would be honest.
    """
    boundary, flipped = edge_defects(faces)
    if boundary or flipped:
        raise GeometryError(
            source,
            f"the volume mass model needs a closed, consistently oriented mesh; this one has "
            f"{boundary} boundary edges and {flipped} inconsistently oriented or non-manifold "
            f"edges (use the surface mass model, inertia: surface)",
        )
    origin, a, b, c = _corners(vertices, faces)
    signed = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    volume = float(signed.sum())
    if abs(volume) <= 1e-12 * float(np.abs(signed).sum()):
        raise GeometryError(source, "the mesh encloses no volume")
    first = (signed[:, None] * (a + b + c)).sum(axis=0) / 4.0
    second = _second_moment_sum(a, b, c, signed) / 20.0
    if volume < 0:  # faces oriented inwards: same solid, opposite sign
        volume, first, second = -volume, -first, -second
    return _tensor(volume, first, second, origin)


# A symmetric 6-point rule on the triangle, exact for polynomials of degree 4
# (Strang & Fix / Dunavant), in barycentric coordinates; weights sum to 1.
_RULE_A = (0.445948490915965, 0.108103018168070, 0.223381589678011)
_RULE_B = (0.091576213509771, 0.816847572980459, 0.109951743655322)


def evaluation_set(geometry: Geometry, model: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted points that represent the mass model for higher moments.

    For meshes, the quadrature points of a degree-4 rule on every face
    (weights = area × rule weight), so third and fourth moments of the surface
    are exact; they move rigidly with the mesh, which makes everything derived
    from them equivariant. For point masses, the points with unit weights.

    Returns
    -------
    points : (k, 3) float
    weights : (k,) float
    """
    if model in ("points", "vertices") or geometry.faces is None:
        cloud = geometry.all_vertices
        return cloud, np.ones(cloud.shape[0])
    v, f = geometry.vertices, geometry.faces
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = geometry.face_areas
    if f.shape[0] > thresholds.fine_rule_max_faces:
        # Faces this small make the centroid rule accurate to O(h²), and the
        # rule still moves rigidly with the mesh.
        return (a + b + c) / 3.0, area
    pts: list[NDArray[np.float64]] = []
    wts: list[NDArray[np.float64]] = []
    for p, q, w in (_RULE_A, _RULE_B):
        for bary in ((p, p, q), (p, q, p), (q, p, p)):
            pts.append(bary[0] * a + bary[1] * b + bary[2] * c)
            wts.append(w * area)
    return np.concatenate(pts), np.concatenate(wts)
