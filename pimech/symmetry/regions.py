"""Where a rotated copy deviates: the deviating samples of one rotation grouped into regions
and measured (:class:`~pimech.symmetry.evidence.Evidence` says what each measure means)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..frame import perpendicular_basis
from ..thresholds import thresholds
from .evidence import NOTHING, Evidence
from .lines import Line


def _balance(points: NDArray[np.float64], line: Line) -> float:
    rel = points - line.p
    rel = rel - np.outer(rel @ line.u, line.u)
    e1, e2 = perpendicular_basis(line.u)
    radius = np.linalg.norm(rel, axis=1)
    resultant = np.hypot(float((rel @ e1).sum()), float((rel @ e2).sum()))
    return resultant / max(float(radius.sum()), 1e-300)


def locate(samples: NDArray[np.float64], distances: NDArray[np.float64], limit: float, line: Line,
           diameter: float, spacing: float, outside: NDArray[np.bool_] | None = None) -> Evidence:
    """The evidence of one rotation about ``line``.

    Parameters
    ----------
    samples : (m, 3) float
        The surface samples (local coordinates) that were moved.
    distances : (2m,) float
        Their deviations, forward half then backward half (:meth:`SurfaceOracle.deviations`).
        Either half deviating puts the sample's own place on the surface in a region.
    limit : float
        The tolerance distance beyond which a sample deviates.
    spacing : float
        The typical distance between neighbouring ``samples``
        (:attr:`SurfaceOracle.fine_spacing <pimech.symmetry.oracle.SurfaceOracle.fine_spacing>`).
    outside : (k,) bool, optional
        For the ``k`` deviating entries of ``distances`` in order: does the
        moved sample lie outside the solid? ``None`` where there is no solid.
    """
    m = samples.shape[0]
    deviating = (distances[:m] > limit) | (distances[m:] > limit)
    points = samples[deviating]
    if points.shape[0] == 0:
        return NOTHING
    pairs = cKDTree(points).query_pairs(thresholds.region_link * spacing, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points), len(points)))
    count, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    largest = points[labels == int(np.argmax(sizes))]
    extent = float(np.linalg.norm(largest.max(axis=0) - largest.min(axis=0))) / max(diameter, 1e-300)
    protrusion = None if outside is None or outside.size == 0 else float(outside.mean())
    return Evidence(int(count), float(sizes.max() / len(points)), extent, _balance(points, line),
                    _balance(largest, line), protrusion)
