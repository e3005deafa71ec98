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
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..geometry import Geometry
from ..normalize import edge_defects, signed_volume
from ..process import limit_open3d
from ..thresholds import thresholds

#: Bytes of query results an oracle remembers (one model's runs need ~10-40 MB).
_MEMO_BYTES = 64 * 1024 * 1024


def _nbytes(value: Any) -> int:
    return sum(a.nbytes for a in value) if isinstance(value, tuple) else int(value.nbytes)


def surface_samples(vertices: NDArray[np.float64], faces: NDArray[np.int64], count: int,
                    areas: NDArray[np.float64] | None = None, seed: int | None = None,
                    return_faces: bool = False) -> Any:
    """``count`` area-uniform samples with a fixed seed (and, on request, their faces).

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
    tri = faces[idx]
    points = ((1 - r1)[:, None] * vertices[tri[:, 0]] + (r1 * (1 - r2))[:, None] * vertices[tri[:, 1]]
              + (r1 * r2)[:, None] * vertices[tri[:, 2]])
    return (points, idx) if return_faces else points


def move(points: NDArray[np.float64], rotations: NDArray[np.float64],
         centres: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R_k (x − p_k) + p_k`` for ``(m, 3)`` points and ``k`` motions: ``(k, m, 3)``."""
    local = points[None, :, :] - centres[:, None, :]
    return np.einsum("kij,kmj->kmi", rotations, local) + centres[:, None, :]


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

    def __init__(self, geometry: Geometry, centre: NDArray[np.float64]) -> None:
        import open3d

        o3d: Any = open3d
        limit_open3d(o3d)
        self._o3d = o3d
        self.centre = np.asarray(centre, dtype=np.float64)
        local = geometry.vertices - self.centre
        self.is_mesh = geometry.faces is not None
        counts = {"coarse": thresholds.coarse_samples, "refine": thresholds.refine_samples,
                  "fine": thresholds.fine_samples}
        if geometry.faces is not None:
            areas = geometry.face_areas
            self.samples = {k: surface_samples(local, geometry.faces, n, areas, thresholds.sampling_seed + i)
                            for i, (k, n) in enumerate(counts.items())}
            self.samples["profile"] = self.samples["coarse"][: thresholds.profile_samples]
            boundary, inconsistent = edge_defects(geometry.faces)
            self.solid = not boundary and not inconsistent and signed_volume(local, geometry.faces) > 0
            self.scene = o3d.t.geometry.RaycastingScene()
            self.scene.add_triangles(o3d.core.Tensor(local.astype(np.float32)),
                                     o3d.core.Tensor(geometry.faces.astype(np.uint32)))
            # The coarse screen asks the same question of a dense sampling
            # (KD-tree, point-to-plane against each sample's face): its cost
            # does not grow with the mesh, while exact queries far from the
            # surface cost several µs on a large BVH.
            indexed, face = surface_samples(local, geometry.faces, thresholds.indexed_samples, areas,
                                            thresholds.sampling_seed + 7, return_faces=True)
            v, f = local, geometry.faces[face]
            cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
            normals = cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-300)
        else:
            self.solid = False
            step = max(1, local.shape[0] // thresholds.max_indexed_points)
            indexed = local[::step]
            self.samples = {}
            for k, n in counts.items():
                stride = max(1, indexed.shape[0] // n)
                offset = {"coarse": 0, "refine": stride // 3, "fine": (2 * stride) // 3}[k]
                self.samples[k] = indexed[offset::stride][:n]
            self.samples["profile"] = self.samples["coarse"][: thresholds.profile_samples]
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(indexed))
            cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
            normals = np.asarray(cloud.normals, dtype=np.float64)
        self._points, self._normals = indexed, normals
        fine = self.samples["fine"]
        if fine.shape[0] > 1:
            neighbours, _ = cKDTree(fine).query(fine, min(7, fine.shape[0]))
            self.fine_spacing = float(np.median(neighbours[:, -1]))
        else:
            self.fine_spacing = 0.0
        self._memo: OrderedDict[tuple[str, bool, bytes], Any] = OrderedDict()
        self._memo_bytes = 0
        self.index = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(indexed.astype(np.float32)))
        self.index.knn_index()
        # A point of the surface lies within about the nearest-other-sample
        # distance of some sample: that much lateral offset is the floor.
        probe = self.samples["fine"] if not self.is_mesh else indexed[:: max(1, indexed.shape[0] // 4000)]
        idx, d2 = self.index.knn_search(o3d.core.Tensor(probe.astype(np.float32)), 2)
        other = np.sqrt(np.maximum(d2.numpy()[:, 1].astype(np.float64), 0.0))
        self.spacing = float(np.quantile(other, 0.9)) if other.size else 0.0
        if self.is_mesh:
            self.floor = np.zeros(0)  # exact distances: an exact symmetry measures zero
        else:
            # The floor: each sample measured against its nearest *other*
            # point, as a symmetry that is exact up to the cloud's noise is.
            j = idx.numpy()[:, 1].astype(np.int64)
            self.floor = self._plane_distance(probe - indexed[j], normals[j])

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
        key = (kind, flag, digest.digest())
        if key in self._memo:
            self._memo.move_to_end(key)
            return self._memo[key]
        value = compute()
        self._memo[key] = value
        self._memo_bytes += _nbytes(value)
        while self._memo_bytes > _MEMO_BYTES and len(self._memo) > 1:
            self._memo_bytes -= _nbytes(self._memo.popitem(last=False)[1])
        return value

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
        return self.remembered(f"deviations:{which}", exact, (rot, np.ascontiguousarray(cen)),
                                lambda: self._deviations(rot, cen, which, exact))

    def _deviations(self, rot: NDArray[np.float64], cen: NDArray[np.float64], which: str, exact: bool
                    ) -> NDArray[np.float64]:
        pts = self.samples[which]
        fwd = move(pts, rot, cen)
        bwd = move(pts, np.swapaxes(rot, 1, 2), cen)
        queries = np.concatenate([fwd, bwd], axis=1).reshape(-1, 3)
        return self.distance(queries, exact=exact).reshape(rot.shape[0], 2 * pts.shape[0])
