"""How far a rotated copy of a shape lies from the shape itself.

For a rotation ``S`` (PA frame, about the centroid) and surface samples ``P``,
the deviations are the distances of ``S P`` to the shape and of ``Sᵀ P`` to
the shape: the two halves of the bidirectional Chamfer distance of the paper
(``d(P, SP) = d(SᵀP, P)``), so one spatial index answers both.

* Meshes: exact point-to-surface distance with Open3D's ``RaycastingScene``:
  an exact symmetry gives zero, there is no sampling floor.
* Point clouds: nearest-neighbour distance with Open3D's KD-tree
  (``open3d.core.nns``). A sampled surface has a floor (the distance to the
  nearest *other* sample), measured on the same samples and subtracted.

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
COARSE_SAMPLES = 400
SAMPLING_SEED = 20240611
#: Clouds larger than this are indexed through a fixed-stride subset.
MAX_INDEXED_POINTS = 400_000


@dataclass(frozen=True)
class Deviation:
    """Per rotation: ``chamfer`` (sum of the two mean distances, as the paper),
    ``mean`` and ``high`` (the near-maximum) in model units, floors removed."""

    chamfer: NDArray[np.float64]
    mean: NDArray[np.float64]
    high: NDArray[np.float64]


def surface_samples(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                    count: int) -> NDArray[np.float64]:
    """``count`` area-uniform samples with a fixed seed.

    The random numbers choose faces (by cumulative area) and barycentric
    coordinates, so the samples of a rigidly moved mesh are the moved samples.
    """
    rng = np.random.default_rng(SAMPLING_SEED)
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cum = np.cumsum(area)
    idx = np.minimum(np.searchsorted(cum, rng.random(count) * cum[-1]), len(area) - 1)
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    return ((1 - r1)[:, None] * a[idx] + (r1 * (1 - r2))[:, None] * b[idx]
            + (r1 * r2)[:, None] * c[idx])


class DeviationOracle:
    """Deviation of rotated copies, for one shape in its PA frame.

    Parameters
    ----------
    geometry : Geometry
    centroid : (3,) float
    rotation : (3, 3) float
        The PA frame ``V``; rotations passed to :meth:`measure` are PA-frame.
    """

    def __init__(self, geometry: Geometry, centroid: NDArray[np.float64],
                 rotation: NDArray[np.float64]) -> None:
        import open3d

        o3d: Any = open3d

        self._o3d: Any = o3d
        pa = (geometry.vertices - centroid) @ rotation
        self.is_mesh = geometry.faces is not None
        if geometry.faces is not None:
            self.samples = surface_samples(pa, geometry.faces, FINE_SAMPLES)
            self.scene = o3d.t.geometry.RaycastingScene()
            self.scene.add_triangles(o3d.core.Tensor(pa.astype(np.float32)),
                                     o3d.core.Tensor(geometry.faces.astype(np.uint32)))
            self.floor_mean = self.floor_high = 0.0
            self.coarse_floor_mean = self.coarse_floor_high = 0.0
        else:
            step = max(1, pa.shape[0] // MAX_INDEXED_POINTS)
            indexed = pa[::step]
            self.index = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(indexed.astype(np.float32)))
            self.index.knn_index()
            sample_step = max(1, indexed.shape[0] // FINE_SAMPLES)
            self.samples = indexed[::sample_step][:FINE_SAMPLES]
            # Floor: distance from each sample to its nearest other point.
            _, d2 = self.index.knn_search(o3d.core.Tensor(self.samples.astype(np.float32)), 2)
            nearest_other = np.sqrt(np.maximum(d2.numpy()[:, 1].astype(np.float64), 0.0))
            self.floor_mean = float(nearest_other.mean())
            self.floor_high = float(np.quantile(nearest_other, QUANTILE))
            coarse = nearest_other[self._coarse_index()]
            self.coarse_floor_mean = float(coarse.mean())
            self.coarse_floor_high = float(np.quantile(coarse, QUANTILE))

    def _coarse_index(self) -> NDArray[np.int64]:
        return np.arange(0, self.samples.shape[0], max(1, self.samples.shape[0] // COARSE_SAMPLES))

    def _distances(self, queries: NDArray[np.float64]) -> NDArray[np.float64]:
        q = self._o3d.core.Tensor(queries.astype(np.float32))
        if self.is_mesh:
            return self.scene.compute_distance(q).numpy().astype(np.float64)
        _, d2 = self.index.knn_search(q, 1)
        return np.sqrt(np.maximum(d2.numpy()[:, 0].astype(np.float64), 0.0))

    def measure(self, rotations: NDArray[np.float64], coarse: bool = False) -> Deviation:
        """Deviations of ``(k, 3, 3)`` PA-frame rotations."""
        rot = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
        pts = self.samples[self._coarse_index()] if coarse else self.samples
        m = pts.shape[0]
        # Row i of (S p) is p @ Sᵀ; forward and backward halves per rotation.
        fwd = np.einsum("kij,mj->kmi", rot, pts)
        bwd = np.einsum("kji,mj->kmi", rot, pts)
        d = self._distances(np.concatenate([fwd, bwd], axis=1).reshape(-1, 3)).reshape(-1, 2 * m)
        floor_mean = self.coarse_floor_mean if coarse else self.floor_mean
        floor_high = self.coarse_floor_high if coarse else self.floor_high
        chamfer = d[:, :m].mean(axis=1) + d[:, m:].mean(axis=1)
        mean = np.maximum(d.mean(axis=1) - floor_mean, 0.0)
        high = np.maximum(np.quantile(d, QUANTILE, axis=1) - floor_high, 0.0)
        return Deviation(chamfer, mean, high)
