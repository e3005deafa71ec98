"""How far a rotated copy of a shape lies from the shape itself.

For a rotation ``S`` (PA frame, about the centroid) and surface samples ``P``,
the deviations are the distances of ``S P`` to the shape and of ``Sᵀ P`` to
the shape: the two halves of the bidirectional Chamfer distance of the paper
(``d(P, SP) = d(SᵀP, P)``), so one spatial index answers both.

* Coarse stage (every candidate): nearest-neighbour distance with Open3D's
  KD-tree (``open3d.core.nns``) to the cloud, or to a dense sampling of a
  mesh. A sampled surface has a floor (the distance to the nearest *other*
  sample), measured on the same samples and subtracted.
* Fine stage (candidates that passed): for meshes, exact point-to-surface
  distance with Open3D's ``RaycastingScene`` — an exact symmetry gives zero,
  there is no sampling floor; for clouds, the KD-tree with its floor.

All rotations of a batch are stacked into one query.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import Geometry

#: The near-maximum deviation: the 99.8th percentile, so that a feature
#: covering 0.2% of the samples (a 5%-of-diameter knob on a part) counts, and
#: a handful of outliers in a scanned cloud does not.
QUANTILE = 0.998
FINE_SAMPLES = 4000
COARSE_SAMPLES = 160
SAMPLING_SEED = 20240611
#: Clouds larger than this are indexed through a fixed-stride subset.
MAX_INDEXED_POINTS = 400_000
#: Surface samples indexed for the coarse stage of a mesh.
INDEXED_SURFACE_SAMPLES = 20_000


@dataclass(frozen=True)
class Deviation:
    """Per rotation, in model units, sampling floors removed: ``chamfer`` (the
    paper's sum of the two mean distances), ``mean`` (their average) and
    ``high`` (the near-maximum)."""

    chamfer: NDArray[np.float64]
    mean: NDArray[np.float64]
    high: NDArray[np.float64]


def surface_samples(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                    count: int, areas: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """``count`` area-uniform samples with a fixed seed.

    The random numbers choose faces (by cumulative area) and barycentric
    coordinates, so the samples of a rigidly moved mesh are the moved samples.
    """
    rng = np.random.default_rng(SAMPLING_SEED)
    if areas is None:
        a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
        areas = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cum = np.cumsum(areas)
    idx = np.minimum(np.searchsorted(cum, rng.random(count) * cum[-1]), len(areas) - 1)
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    tri = faces[idx]
    return ((1 - r1)[:, None] * vertices[tri[:, 0]] + (r1 * (1 - r2))[:, None] * vertices[tri[:, 1]]
            + (r1 * r2)[:, None] * vertices[tri[:, 2]])


class DeviationOracle:
    """Deviation of rotated copies, for one shape in its PA frame.

    Parameters
    ----------
    geometry : Geometry
    centroid : (3,) float
    rotation : (3, 3) float
        The PA frame ``V``; rotations passed to :meth:`measure` are PA-frame.
    floor_cap : float
        Largest sampling floor subtracted (model units).
    """

    def __init__(self, geometry: Geometry, centroid: NDArray[np.float64],
                 rotation: NDArray[np.float64], floor_cap: float = np.inf) -> None:
        import open3d

        o3d: Any = open3d
        self._o3d = o3d
        self.floor_cap = floor_cap
        pa = (geometry.vertices - centroid) @ rotation
        self.is_mesh = geometry.faces is not None
        if geometry.faces is not None:
            # Coarse stage: nearest neighbours in a dense surface sampling
            # (bounded cost even far from the surface, where closest-point
            # queries on the BVH slow down); fine stage: exact distances.
            areas = geometry.face_areas  # rotation-invariant: computed once
            indexed = surface_samples(pa, geometry.faces, INDEXED_SURFACE_SAMPLES, areas)
            self.fine_samples = surface_samples(pa, geometry.faces, FINE_SAMPLES, areas)
            self.scene = o3d.t.geometry.RaycastingScene()
            self.scene.add_triangles(o3d.core.Tensor(pa.astype(np.float32)),
                                     o3d.core.Tensor(geometry.faces.astype(np.uint32)))
        else:
            step = max(1, pa.shape[0] // MAX_INDEXED_POINTS)
            indexed = pa[::step]
            sample_step = max(1, indexed.shape[0] // FINE_SAMPLES)
            self.fine_samples = indexed[::sample_step][:FINE_SAMPLES]
        self.index = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(indexed.astype(np.float32)))
        self.index.knn_index()
        coarse_step = max(1, indexed.shape[0] // COARSE_SAMPLES)
        self.coarse_samples = indexed[::coarse_step][:COARSE_SAMPLES]
        # Floor of a sampled surface: distance from a sample to its nearest
        # other sample (the same law as from a random surface point).
        self.coarse_floor_mean, self.coarse_floor_high = self._floor(self.coarse_samples)
        if self.is_mesh:
            self.floor_mean = self.floor_high = 0.0
        else:
            self.floor_mean, self.floor_high = self._floor(self.fine_samples)

    def _floor(self, samples: NDArray[np.float64]) -> tuple[float, float]:
        _, d2 = self.index.knn_search(self._o3d.core.Tensor(samples.astype(np.float32)), 2)
        nearest_other = np.sqrt(np.maximum(d2.numpy()[:, 1].astype(np.float64), 0.0))
        # A cloud too sparse to show its surface must not excuse any deviation:
        # the floor is capped (at the tolerance), so sparse clouds decide strictly.
        return (min(float(nearest_other.mean()), self.floor_cap),
                min(float(np.quantile(nearest_other, QUANTILE)), self.floor_cap))

    def _distances(self, queries: NDArray[np.float64], exact: bool) -> NDArray[np.float64]:
        q = self._o3d.core.Tensor(queries.astype(np.float32))
        if exact:
            return self.scene.compute_distance(q).numpy().astype(np.float64)
        _, d2 = self.index.knn_search(q, 1)
        return np.sqrt(np.maximum(d2.numpy()[:, 0].astype(np.float64), 0.0))

    def measure(self, rotations: NDArray[np.float64], coarse: bool = False,
                exact: bool | None = None) -> Deviation:
        """Deviations of ``(k, 3, 3)`` PA-frame rotations.

        ``coarse`` uses the small sample set; ``exact`` (default: fine stage of
        a mesh) uses point-to-surface distances, which are also smooth in the
        rotation and so what axis refinement minimises.
        """
        rot = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
        pts = self.coarse_samples if coarse else self.fine_samples
        exact = (self.is_mesh and not coarse) if exact is None else (exact and self.is_mesh)
        m = pts.shape[0]
        # Row i of (S p) is p @ Sᵀ; forward and backward halves per rotation.
        fwd = np.einsum("kij,mj->kmi", rot, pts)
        bwd = np.einsum("kji,mj->kmi", rot, pts)
        queries = np.concatenate([fwd, bwd], axis=1).reshape(-1, 3)
        d = self._distances(queries, exact=exact).reshape(-1, 2 * m)
        if exact:
            floor_mean = floor_high = 0.0
        elif coarse:
            floor_mean, floor_high = self.coarse_floor_mean, self.coarse_floor_high
        else:
            floor_mean, floor_high = self.floor_mean, self.floor_high
        # The paper's bidirectional Chamfer distance, each half floor-corrected.
        chamfer = (np.maximum(d[:, :m].mean(axis=1) - floor_mean, 0.0)
                   + np.maximum(d[:, m:].mean(axis=1) - floor_mean, 0.0))
        mean = np.maximum(d.mean(axis=1) - floor_mean, 0.0)
        high = np.maximum(np.quantile(d, QUANTILE, axis=1) - floor_high, 0.0)
        return Deviation(chamfer, mean, high)
