"""Objects and point-cloud datasets for the canonical-label experiment.

Every object is a triangle mesh in an arbitrary *model frame*: an analytic
shape built in its design frame (symmetry axes along the coordinate axes) is
moved by a seeded random rigid motion, as CAD models come in arbitrary frames.
Its true rotation group is known from the design and is carried, in the model
frame, as :class:`pimech.metrics.Symmetries` for evaluation; the label schemes
never see it (pimech and the paper's recipe detect their own groups).

A sample is a rotation ``R`` (uniform on SO(3)) and the observed cloud
``R x + noise`` of ``n`` surface points ``x``, centred on its own mean and
divided by the object's diameter. With ``partial`` a random half-space cut,
as seen from a random side, keeps 50–80 % of the surface before sampling.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from pimech.bop import object_number
from pimech.io import MESH_FORMATS
from pimech.metrics import Symmetries
from pimech.rotations import axis_angle
from pimech.symmetry.groups import close_group, cyclic, dihedral

#: The analytic objects, one per group type (names as in SPEC.md).
GROUP_TYPES = ("C1", "C2", "D2", "C_inf", "D_inf", "D6", "O")

#: Gaussian noise on every observed point, as a fraction of the diameter.
NOISE = 0.005


@dataclass(frozen=True)
class ObjectModel:
    """One object: a mesh in its model frame and its true symmetries.

    Attributes
    ----------
    name : str
    group : str
        The true group type (``"C1"`` … ``"O"``), or the annotated/detected
        one for a model read from a folder.
    vertices : (V, 3) float
    faces : (F, 3) int
    symmetries : Symmetries
        Model-frame symmetries for :mod:`pimech.metrics`.
    diameter : float
    truth : str
        Where ``symmetries`` came from (``"design"``, ``"models_info"``, ``"pimech"``).
    """

    name: str
    group: str
    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    symmetries: Symmetries
    diameter: float
    truth: str = "design"


# ---------------------------------------------------------------- the shapes
def _hull(points: NDArray[np.float64]) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(points)


def _c1() -> trimesh.Trimesh:
    # A scalene wedge: no symmetry, and (unlike a random blob, which is nearly
    # an ellipsoid) an orientation that coarse features decide.
    return _hull(np.array([[0, 0, 0], [2, 0, 0], [0, 1, 0], [2, 0.4, 0], [0, 0, 0.5], [0.6, 0, 1.0],
                           [0, 0.8, 0.3]], float))


def _c2() -> trimesh.Trimesh:
    # A chiral point set and its half-turn about z: exactly C2.
    base = np.random.default_rng(7).normal(size=(7, 3)) * [1.0, 0.6, 0.8] + [0.6, 0.2, 0.0]
    return _hull(np.concatenate([base, base * [-1, -1, 1]]))


SHAPES = {
    "C1": _c1,
    "C2": _c2,
    "D2": lambda: trimesh.creation.box((1.0, 2.0, 3.0)),
    "C_inf": lambda: trimesh.creation.cone(0.6, 1.5, sections=96),
    "D_inf": lambda: trimesh.creation.cylinder(0.5, 2.0, sections=96),
    "D6": lambda: trimesh.creation.cylinder(1.0, 0.8, sections=6),
    "O": lambda: trimesh.creation.box((1.0, 1.0, 1.0)),
}


def _design_group(group: str) -> tuple[list[NDArray[np.float64]], NDArray[np.float64] | None]:
    """The true group in the design frame: finite part and continuous axis (z)."""
    z, x = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    if group == "C1":
        return [np.eye(3)], None
    if group == "C2":
        return cyclic(z, 2), None
    if group == "D2":
        return dihedral(z, 2, x), None
    if group == "D6":
        # trimesh puts a vertex of the hexagon on +x: the half-turn axes are x and its turns by 30°.
        return dihedral(z, 6, x), None
    if group == "C_inf":
        return [np.eye(3)], z
    if group == "D_inf":
        return [np.eye(3), axis_angle(x, np.pi)], z
    if group == "O":
        out = close_group([axis_angle(z, np.pi / 2), axis_angle(x, np.pi / 2)])
        assert out is not None and len(out) == 24
        return out, None
    raise ValueError(f"no analytic shape for group {group!r}")


def model_symmetries(discrete: list[NDArray[np.float64]], axis: NDArray[np.float64] | None,
                     centre: NDArray[np.float64]) -> Symmetries:
    """Rotations about ``centre`` as BOP-style model-frame symmetries."""
    mats = np.zeros((len(discrete), 4, 4))
    for k, d in enumerate(discrete):
        mats[k, :3, :3] = d
        mats[k, :3, 3] = centre - d @ centre
        mats[k, 3, 3] = 1.0
    cont = () if axis is None else ((axis / np.linalg.norm(axis), centre),)
    return Symmetries(mats, cont)


def analytic_object(group: str, seed: int) -> ObjectModel:
    """The analytic object of ``group``, moved into a seeded arbitrary model frame."""
    mesh = SHAPES[group]()
    rng = np.random.default_rng([seed, GROUP_TYPES.index(group)])
    q = Rotation.random(random_state=rng).as_matrix()
    shift = rng.normal(size=3) * 40.0
    design = np.asarray(mesh.vertices, float) - np.asarray(mesh.bounds, float).mean(axis=0)
    vertices = design @ q.T + shift
    discrete, axis = _design_group(group)
    sym = model_symmetries([q @ d @ q.T for d in discrete], None if axis is None else q @ axis, shift)
    return ObjectModel(group, group, vertices, np.asarray(mesh.faces, np.int64), sym,
                       float(_diameter(vertices)))


def analytic_objects(seed: int, groups: tuple[str, ...] = GROUP_TYPES) -> list[ObjectModel]:
    return [analytic_object(g, seed) for g in groups]


def _diameter(points: NDArray[np.float64]) -> float:
    from pimech.measure import diameter

    return float(diameter(points))


def model_paths(folder: Path) -> list[Path]:
    """Every mesh file under ``folder``, sorted."""
    paths = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower().lstrip(".") in MESH_FORMATS)
    if not paths:
        raise ValueError(f"--models {folder}: no mesh files ({', '.join(MESH_FORMATS)}) found")
    return paths


def folder_object(path: Path, folder: Path) -> ObjectModel:
    """One model from ``--models``, with its truth.

    The true symmetries come from a BOP ``models_info.json`` beside the model
    when there is one (``obj_000001.ply`` → key ``"1"``); otherwise from
    pimech's own report, recorded as ``truth="pimech"`` (the evaluation then
    measures the labels against pimech's group, which a reader must know).
    """
    import pimech

    geometry = pimech.load(path)
    report = pimech.analyze(geometry, name=path.name)
    group = report.require_symmetry().name
    info = _models_info(path)
    sym, truth = (Symmetries.from_bop(info), "models_info") if info is not None else \
        (Symmetries.from_report(report), "pimech")
    return ObjectModel(str(path.relative_to(folder)), group, np.asarray(geometry.vertices, float),
                       np.asarray(geometry.faces, np.int64), sym, report.diameter, truth)


def _models_info(path: Path) -> dict | None:
    info_path = path.parent / "models_info.json"
    if not info_path.is_file():
        return None
    table = json.loads(info_path.read_text())
    number = object_number(path)
    return table.get(str(number)) if number is not None else None


# ---------------------------------------------------------------- the clouds
@dataclass(frozen=True)
class Split:
    """Observed clouds and their true model-frame rotations.

    Attributes
    ----------
    points : (N, n, 3) float32
    rotations : (N, 3, 3) float64
    """

    points: NDArray[np.float32]
    rotations: NDArray[np.float64]


def random_rotations(n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    return Rotation.random(n, random_state=rng).as_matrix().reshape(n, 3, 3)


def observe(obj: ObjectModel, rotations: NDArray[np.float64], n_points: int, rng: np.random.Generator,
            partial: bool = False) -> NDArray[np.float32]:
    """Observed clouds ``(N, n_points, 3)`` of ``obj`` in the given rotations."""
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    count = len(rotations)
    # Oversample when cutting, so every cut keeps enough points to draw from.
    pool = n_points * (3 if partial else 1)
    flat, _ = trimesh.sample.sample_surface(mesh, count * pool, seed=int(rng.integers(0, 2**31)))
    samples = np.asarray(flat, float).reshape(count, pool, 3)
    centred = samples - obj.vertices.mean(axis=0)
    seen = np.einsum("nij,npj->npi", rotations, centred)
    if partial:
        seen = _cut(seen, n_points, rng)
    seen = seen + rng.normal(scale=NOISE * obj.diameter, size=seen.shape)
    seen = seen - seen.mean(axis=1, keepdims=True)
    return (seen / obj.diameter).astype(np.float32)


def _cut(clouds: NDArray[np.float64], n_points: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """Per cloud, keep the points beyond a random plane (50–80 % of them), resampled to ``n_points``."""
    out = np.empty((len(clouds), n_points, 3))
    for k, cloud in enumerate(clouds):
        direction = rng.normal(size=3)
        heights = cloud @ (direction / np.linalg.norm(direction))
        keep = cloud[heights >= np.quantile(heights, rng.uniform(0.2, 0.5))]
        out[k] = keep[rng.choice(len(keep), n_points, replace=len(keep) < n_points)]
    return out


def dataset(obj: ObjectModel, n_train: int, n_test: int, n_points: int, seed: int,
            partial: bool = False) -> tuple[Split, Split]:
    """Train and test splits of disjoint random poses (split by pose), seeded per object."""
    rng = np.random.default_rng([seed, _stable(obj.name)])
    rotations = random_rotations(n_train + n_test, rng)
    points = observe(obj, rotations, n_points, rng, partial)
    return (Split(points[:n_train], rotations[:n_train]), Split(points[n_train:], rotations[n_train:]))


def _stable(name: str) -> int:
    # Python's hash() is salted per process; seeds must not be.
    return zlib.crc32(name.encode())
