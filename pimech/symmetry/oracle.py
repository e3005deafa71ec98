"""How far a moved copy of a shape lies from the shape itself.

A candidate symmetry is a rotation about a line, ``x ↦ R (x − p) + p``. Its
deviations are the distances of the moved surface samples ``S x`` to the
shape and of ``S⁻¹ x`` to the shape — the two halves of the paper's
bidirectional Chamfer distance (``d(X, SX) = d(S⁻¹X, X)``), so one spatial
index answers both.

* Meshes: exact point-to-surface distances and closest points with Open3D's
  ``RaycastingScene`` (an exact symmetry gives zero: no sampling floor).
  Querying costs ~0.6 µs a point near the surface on this class of machine.
* Clouds: the distance to the nearest point's tangent plane (normals
  estimated from the cloud), plus whatever the lateral offset exceeds the
  cloud's spacing — so a dense clean cloud of a symmetric shape comes close
  to zero too, and a sparse one is decided strictly.

Everything is computed in coordinates centred on the model (``x − centre``),
so a BOP model far from its file's origin keeps its precision in float32.
All rotations of a batch are stacked into one query.

**Colour.** An oracle made with a colour distance, of a model that carries
colour, measures the appearance convention: each moved sample also compares
its own colour with the surface colour where it lands (the closest point's
face and barycentric coordinates; on the coarse screen, and for a point
cloud, the nearest indexed sample's, or any within the colour's reach of it),
and deviates by the larger of its distance and its colour
deviation (:mod:`.colour`). :meth:`SurfaceOracle.geometric` is the same
oracle without colour, sharing every query it already answered.
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .._open3d import load_open3d
from ..appearance import decision_spacing
from ..geometry import Geometry
from ..normalize import edge_defects, signed_volume
from ..process import limit_open3d
from ..thresholds import thresholds
from .colour import SurfaceColour


def _sample_counts() -> dict[str, int]:
    """The decision's sample sets and their sizes (read when an oracle is made: thresholds may be
    overridden)."""
    return {"coarse": thresholds.coarse_samples, "refine": thresholds.refine_samples,
            "fine": thresholds.fine_samples}


#: Bytes of query results an oracle remembers (one model's runs need ~10-40 MB).
_MEMO_BYTES = 64 * 1024 * 1024


def _nbytes(value: Any) -> int:
    return sum(_nbytes(a) for a in value) if isinstance(value, tuple) else int(value.nbytes)


def surface_samples(vertices: NDArray[np.float64], faces: NDArray[np.int64], count: int,
                    areas: NDArray[np.float64] | None = None, seed: int | None = None,
                    return_faces: bool = False) -> Any:
    """``count`` area-uniform samples with a fixed seed (and, on request, their faces and
    barycentric coordinates ``(count, 3)``).

    The random numbers choose faces (by cumulative area) and barycentric
    coordinates, so the samples of a rigidly moved mesh are the moved samples.
    """
    rng = np.random.default_rng(thresholds.sampling_seed if seed is None else seed)
    if areas is None:
        a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
        areas = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cum = np.cumsum(areas)
    idx = np.minimum(np.searchsorted(cum, rng.random(count) * cum[-1]), len(areas) - 1)
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    bary = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)
    points = np.einsum("nk,nkc->nc", bary, vertices[faces[idx]])
    return (points, idx, bary) if return_faces else points


def move(points: NDArray[np.float64], rotations: NDArray[np.float64],
         centres: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R_k (x − p_k) + p_k`` for ``(m, 3)`` points and ``k`` motions: ``(k, m, 3)``."""
    local = points[None, :, :] - centres[:, None, :]
    return np.einsum("kij,kmj->kmi", rotations, local) + centres[:, None, :]


class _Memo:
    """Query results by key, least recently used dropped beyond :data:`_MEMO_BYTES`; shared by an
    oracle and its :meth:`~SurfaceOracle.geometric` twin."""

    def __init__(self) -> None:
        self.values: OrderedDict[tuple[str, bool, bytes], Any] = OrderedDict()
        self.bytes = 0

    def get(self, key: tuple[str, bool, bytes], compute: Any) -> Any:
        if key in self.values:
            self.values.move_to_end(key)
            return self.values[key]
        value = compute()
        self.values[key] = value
        self.bytes += _nbytes(value)
        while self.bytes > _MEMO_BYTES and len(self.values) > 1:
            self.bytes -= _nbytes(self.values.popitem(last=False)[1])
        return value


class SurfaceOracle:
    """Distances to one shape, and its fixed sample sets.

    Parameters
    ----------
    geometry : Geometry
    centre : (3,) float
        Model-frame point the local coordinates are centred on (the centroid).

    Attributes
    ----------
    samples : dict
        ``"coarse"``, ``"refine"``, ``"fine"``: ``(m, 3)`` local sample sets.
    is_mesh : bool
    spacing : float
        0 for meshes; for clouds the distance below which a lateral offset
        from the nearest point does not count (its sampling floor).
    floor : (m,) float
        Empty for meshes; for clouds the distances an exact symmetry would
        show (each fine sample against its nearest other point): the noise.
    solid : bool
        The mesh is closed and oriented outwards: it bounds a solid, and
        :meth:`outside` can tell its inside from its outside.
    fine_spacing : float
        The typical distance between neighbouring fine samples (the median
        distance to the 6th nearest): what connects a region of them.
    """

    def __init__(self, geometry: Geometry, centre: NDArray[np.float64], colour_distance: float | None = None
                 ) -> None:
        o3d = load_open3d()
        limit_open3d(o3d)
        self._o3d = o3d
        self.centre = np.asarray(centre, dtype=np.float64)
        local = geometry.vertices - self.centre
        self.is_mesh = geometry.faces is not None
        self.colour: SurfaceColour | None = None
        self.sample_lab: dict[str, NDArray[np.float32]] = {}
        self._coloured = False  # queries record where they land (kept by the geometric twin)
        self.reach: float | None = None
        if geometry.faces is not None:
            indexed, normals = self._mesh_setup(geometry, local, colour_distance)
        else:
            indexed, normals = self._cloud_setup(geometry, local, colour_distance)
        self.samples["profile"] = self.samples["coarse"][: thresholds.profile_samples]
        if self.colour is not None:
            self.sample_lab["profile"] = self.sample_lab["coarse"][: thresholds.profile_samples]
            self.colour.measure_noise(self.samples["fine"], self.sample_lab["fine"])
        self._points, self._normals = indexed, normals
        self._memo = _Memo()
        self.index = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(indexed.astype(np.float32)))
        self.index.knn_index()
        self._measure_spacing(indexed, normals)

    def _mesh_setup(self, geometry: Geometry, local: NDArray[np.float64], colour_distance: float | None
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A mesh's sample sets on its surface, its raycasting scene, and the dense indexed sampling
        with its faces' normals (returned); its colour where ``colour_distance`` is given."""
        assert geometry.faces is not None
        o3d = self._o3d
        areas = geometry.face_areas
        drawn = {k: surface_samples(local, geometry.faces, n, areas, thresholds.sampling_seed + i, True)
                 for i, (k, n) in enumerate(_sample_counts().items())}
        self.samples = {k: points for k, (points, _, _) in drawn.items()}
        boundary, inconsistent = edge_defects(geometry.faces)
        self.solid = not boundary and not inconsistent and signed_volume(local, geometry.faces) > 0
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(local.astype(np.float32)),
                                 o3d.core.Tensor(geometry.faces.astype(np.uint32)))
        # The coarse screen asks the same question of a dense sampling
        # (KD-tree, point-to-plane against each sample's face): its cost
        # does not grow with the mesh, while exact queries far from the
        # surface cost several µs on a large BVH.
        indexed, face, bary = surface_samples(local, geometry.faces, thresholds.indexed_samples, areas,
                                              thresholds.sampling_seed + 7, return_faces=True)
        if geometry.appearance is not None and colour_distance is not None:
            level = geometry.appearance.levels(areas, decision_spacing(areas))
            self._colour(SurfaceColour(geometry.appearance, level, colour_distance),
                         {k: (f, b) for k, (_, f, b) in drawn.items()}, (face, bary))
        v, f = local, geometry.faces[face]
        cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        return indexed, cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-300)

    def _cloud_setup(self, geometry: Geometry, local: NDArray[np.float64], colour_distance: float | None
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A cloud's indexed points (a fixed stride of it) with their estimated normals (returned), its
        sample sets as interleaved strides of those, and its points' colours where ``colour_distance``
        is given: a point's colour is its own, a landing point's its nearest points' (:meth:`_with_colour`)."""
        self.solid = False
        step = max(1, local.shape[0] // thresholds.max_indexed_points)
        ids = np.arange(0, local.shape[0], step)
        indexed = local[ids]
        chosen: dict[str, NDArray[np.int64]] = {}
        for k, n in _sample_counts().items():
            stride = max(1, ids.shape[0] // n)
            offset = {"coarse": 0, "refine": stride // 3, "fine": (2 * stride) // 3}[k]
            chosen[k] = ids[offset::stride][:n]
        self.samples = {k: local[i] for k, i in chosen.items()}
        if geometry.appearance is not None and colour_distance is not None:
            def point(i: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
                return i, np.ones((i.shape[0], 1))
            self._colour(SurfaceColour(geometry.appearance, None, colour_distance),
                         {k: point(i) for k, i in chosen.items()}, point(ids))
        cloud = self._o3d.geometry.PointCloud(self._o3d.utility.Vector3dVector(indexed))
        cloud.estimate_normals(self._o3d.geometry.KDTreeSearchParamKNN(16))
        return indexed, np.asarray(cloud.normals, dtype=np.float64)

    def _colour(self, colour: SurfaceColour, samples: dict[str, tuple[NDArray[np.int64], NDArray[np.float64]]],
                indexed: tuple[NDArray[np.int64], NDArray[np.float64]]) -> None:
        """Colour the sample sets and the indexed sampling, each given by its primitives and
        barycentric coordinates."""
        self.colour = colour
        self.sample_lab = {k: colour.lab(f, b) for k, (f, b) in samples.items()}
        self._indexed_lab = colour.lab(*indexed)
        self._coloured = True
        self.reach = thresholds.colour_reach * colour.distance

    def _measure_spacing(self, indexed: NDArray[np.float64], normals: NDArray[np.float64]) -> None:
        """The fine samples' spacing, the sampling floor (:attr:`spacing`) and, for a cloud, its noise
        (:attr:`floor`)."""
        fine = self.samples["fine"]
        if fine.shape[0] > 1:
            neighbours, _ = cKDTree(fine).query(fine, min(7, fine.shape[0]))
            self.fine_spacing = float(np.median(neighbours[:, -1]))
        else:
            self.fine_spacing = 0.0
        # A point of the surface lies within about the nearest-other-sample
        # distance of some sample: that much lateral offset is the floor.
        probe = fine if not self.is_mesh else indexed[:: max(1, indexed.shape[0] // 4000)]
        idx, d2 = self.index.knn_search(self._o3d.core.Tensor(probe.astype(np.float32)), 2)
        other = np.sqrt(np.maximum(d2.numpy()[:, 1].astype(np.float64), 0.0))
        self.spacing = float(np.quantile(other, 0.9)) if other.size else 0.0
        if self.is_mesh:
            self.floor = np.zeros(0)  # exact distances: an exact symmetry measures zero
        else:
            # The floor: each sample measured against its nearest *other*
            # point, as a symmetry that is exact up to the cloud's noise is.
            j = idx.numpy()[:, 1].astype(np.int64)
            self.floor = self._plane_distance(probe - indexed[j], normals[j])

    def geometric(self) -> SurfaceOracle:
        """This oracle without colour (the geometry convention), sharing the queries answered so far."""
        if self.colour is None:
            return self
        twin = copy.copy(self)
        twin.colour, twin.sample_lab = None, {}
        return twin

    @cached_property
    def shape(self) -> SurfaceOracle:
        """:meth:`geometric`, made once: what a screen by shape alone asks."""
        return self.geometric()

    @staticmethod
    def _plane_distance(offset: NDArray[np.float64], normal: NDArray[np.float64], spacing: float = 0.0
                        ) -> NDArray[np.float64]:
        across = np.abs(np.einsum("ij,ij->i", offset, normal))
        lateral = np.sqrt(np.maximum(np.einsum("ij,ij->i", offset, offset) - across**2, 0.0))
        return np.hypot(across, np.maximum(lateral - spacing, 0.0))

    def remembered(self, kind: str, flag: bool, arrays: tuple[NDArray[np.float64], ...], compute: Any) -> Any:
        """``compute()``, or what it gave for the same inputs before: the
        conservative and relaxed runs of a close call (:mod:`.review`) repeat
        the standard run's refinements and queries, which are answered from
        here (``kind`` and ``flag`` name the question, ``arrays`` its inputs)."""
        digest = hashlib.blake2b(digest_size=16)
        for a in arrays:
            digest.update(np.ascontiguousarray(a).view(np.uint8).data)
        return self._memo.get((kind, flag, digest.digest()), compute)

    def closest(self, points: NDArray[np.float64], exact: bool = True
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Closest surface points and their unit normals for ``(n, 3)`` local points
        (``exact=False``: the nearest sample of the dense sampling, and its normal)."""
        return self.remembered("closest", exact, (points,), lambda: self._closest(points, exact))

    def _closest(self, points: NDArray[np.float64], exact: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        q = self._o3d.core.Tensor(points.astype(np.float32))
        if self.is_mesh and exact:
            res = self.scene.compute_closest_points(q)
            return (res["points"].numpy().astype(np.float64),
                    res["primitive_normals"].numpy().astype(np.float64))
        idx, _ = self.index.knn_search(q, 1)
        i = idx.numpy()[:, 0].astype(np.int64)
        return self._points[i], self._normals[i]

    def outside(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """For a :attr:`solid`: which of ``(n, 3)`` local points lie outside it (beyond their
        closest point's face, whose normal points out)."""
        near, normal = self.closest(points)
        return np.asarray(np.einsum("ij,ij->i", points - near, normal) > 0.0)

    def distance(self, points: NDArray[np.float64], exact: bool = True) -> NDArray[np.float64]:
        """Distances of ``(n, 3)`` local points to the shape: exact for a mesh
        (unless ``exact=False``), point-to-plane beyond the spacing otherwise."""
        if self.is_mesh and exact:
            q = self._o3d.core.Tensor(points.astype(np.float32))
            return self.scene.compute_distance(q).numpy().astype(np.float64)
        near, normal = self.closest(points, exact=False)
        return self._plane_distance(points - near, normal, self.spacing)

    def deviations(self, rotations: NDArray[np.float64], centres: NDArray[np.float64],
                   which: str = "fine", exact: bool | None = None) -> NDArray[np.float64]:
        """Per motion, the ``2m`` distances of the moved and inversely moved samples.

        ``rotations`` ``(k, 3, 3)`` about ``centres`` ``(k, 3)`` (local coordinates);
        returns ``(k, 2m)``: forward halves first. The coarse set is measured
        against the dense sampling unless ``exact``, the others exactly.
        """
        rot = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
        cen = np.broadcast_to(np.asarray(centres, dtype=np.float64), (rot.shape[0], 3))
        exact = which not in ("coarse", "profile") if exact is None else exact
        kind = f"deviations:{which}:{'colour' if self.colour is not None else 'shape'}"
        return self.remembered(kind, exact, (rot, np.ascontiguousarray(cen)),
                               lambda: self._deviations(rot, cen, which, exact))

    def _deviations(self, rot: NDArray[np.float64], cen: NDArray[np.float64], which: str, exact: bool
                    ) -> NDArray[np.float64]:
        pts = self.samples[which]
        inputs = (rot, np.ascontiguousarray(cen))
        landing = self.remembered(f"landing:{which}", exact, inputs, lambda: self._landing(pts, rot, cen, exact))
        return self._with_colour(landing, self.sample_lab.get(which), exact).reshape(rot.shape[0], 2 * pts.shape[0])

    def measure(self, points: NDArray[np.float64], rotations: NDArray[np.float64], centres: NDArray[np.float64],
                faces: NDArray[np.int64] | None = None, bary: NDArray[np.float64] | None = None
                ) -> NDArray[np.float64]:
        """:meth:`deviations` of other samples (``(m, 3)`` local points, exactly): samples no
        decision saw, to re-measure one on. In the appearance convention their ``faces`` and
        barycentric coordinates give their colour."""
        rot = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
        cen = np.broadcast_to(np.asarray(centres, dtype=np.float64), (rot.shape[0], 3))
        lab = None
        if self.colour is not None:
            assert faces is not None and bary is not None, "a coloured oracle measures samples with their colour"
            lab = self.colour.lab(faces, bary)
        return self._with_colour(self._landing(points, rot, cen, True), lab, True).reshape(rot.shape[0], -1)

    def _with_colour(self, landing: tuple[NDArray[np.float64], tuple[NDArray[Any], ...]],
                     lab: NDArray[np.float32] | None, exact: bool) -> NDArray[np.float64]:
        """The distances of moved samples of colour ``lab``, each raised to its colour deviation: off
        the colour where it landed, and off every colour within the colour's reach of that point (the
        nearest indexed samples, looked up for the copies whose landing colour deviates only)."""
        distances, landed = landing
        if self.colour is None or lab is None:
            return distances
        own = np.tile(lab, (distances.shape[0] // lab.shape[0], 1))
        colour = self.colour.deviation(own, self._landed_lab(landed, exact))
        off = np.flatnonzero(colour > 0.0)
        if off.size:
            assert self.reach is not None
            idx, d2 = self.index.knn_search(self._o3d.core.Tensor(landed[-1][off]), thresholds.colour_neighbours)
            near = self.colour.deviation(own[off, None], self._indexed_lab[idx.numpy().astype(np.int64)])
            reached = np.where(d2.numpy() <= self.reach**2, near, np.inf).min(axis=1)
            colour[off] = np.minimum(colour[off], reached)
        return np.maximum(distances, colour)

    def _landing(self, pts: NDArray[np.float64], rot: NDArray[np.float64], cen: NDArray[np.float64], exact: bool
                 ) -> tuple[NDArray[np.float64], tuple[NDArray[Any], ...]]:
        """The distances of the moved samples ``pts``, and where they land (for their colour): an
        exact query's faces and barycentric coordinates, or the nearest indexed sample; and the
        landing points (float32); nothing for a shape without colour."""
        fwd = move(pts, rot, cen)
        bwd = move(pts, np.swapaxes(rot, 1, 2), cen)
        queries = np.concatenate([fwd, bwd], axis=1).reshape(-1, 3)
        if not self._coloured:
            return self.distance(queries, exact=exact), ()
        if self.is_mesh and exact:
            res = self.scene.compute_closest_points(self._o3d.core.Tensor(queries.astype(np.float32)))
            landing = res["points"].numpy()
            uv = res["primitive_uvs"].numpy()
            bary = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1).astype(np.float32)
            ids = res["primitive_ids"].numpy().astype(np.int32)
            return np.linalg.norm(queries - landing, axis=1), (ids, bary, landing)
        idx, _ = self.index.knn_search(self._o3d.core.Tensor(queries.astype(np.float32)), 1)
        i = idx.numpy()[:, 0].astype(np.int64)
        distances = self._plane_distance(queries - self._points[i], self._normals[i], self.spacing)
        return distances, (i.astype(np.int32), queries.astype(np.float32))

    def _landed_lab(self, landed: tuple[NDArray[Any], ...], exact: bool) -> NDArray[np.float32]:
        """The colour where each copy landed (an exact query's point, or the nearest indexed sample)."""
        if exact and self.is_mesh:
            assert self.colour is not None
            ids, bary, _ = landed
            return self.colour.lab(ids.astype(np.int64), bary.astype(np.float64))
        return self._indexed_lab[landed[0].astype(np.int64)]
