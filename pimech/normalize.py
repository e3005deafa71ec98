"""Mesh clean-up on load: weld, drop degenerate and duplicate faces, orient.

Real files are rarely clean: STL stores every triangle with its own three
corners (a "soup"), exporters repeat faces, and some closed meshes come
inside out. Every analysis starts from the cleaned mesh, so a model's frame,
symmetry and object id do not depend on how it was stored, and a hostile
file of one face repeated a million times costs what one face costs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .thresholds import thresholds


@dataclass(frozen=True)
class Normalization:
    """What clean-up changed (reported as ``normalization`` in the JSON report)."""

    welded_vertices: int = 0
    degenerate_faces: int = 0
    duplicate_faces: int = 0
    flipped: bool = False

    def to_dict(self) -> dict[str, int | bool]:
        return {"welded_vertices": self.welded_vertices, "degenerate_faces": self.degenerate_faces,
                "duplicate_faces": self.duplicate_faces, "flipped": self.flipped}


def _unique_rows(keys: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(first index of each distinct row, inverse)`` for an ``(n, k)`` int64 array."""
    view = np.ascontiguousarray(keys).view(np.dtype((np.void, keys.dtype.itemsize * keys.shape[1])))
    _, first, inverse = np.unique(view.reshape(-1), return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def weld(vertices: NDArray[np.float64], extent: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Merge vertices that coincide within ``thresholds.weld × extent``.

    Coordinates are snapped to a grid of that pitch (far below float32
    resolution, so distinct vertices of any real model stay distinct) and
    equal cells merge. Returns the kept vertex indices and, per input vertex,
    the index of its representative among them.
    """
    pitch = max(thresholds.weld * extent, np.finfo(np.float64).tiny)
    keys = np.round(vertices / pitch).astype(np.int64)
    return _unique_rows(keys)


def drop_degenerate(vertices: NDArray[np.float64], faces: NDArray[np.int64],
                    extent: float) -> NDArray[np.bool_]:
    """Mask of faces with three distinct corners and an area above ``thresholds.zero_area × extent²``."""
    distinct = ((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                & (faces[:, 0] != faces[:, 2]))
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    doubled_area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return distinct & (doubled_area > 2.0 * thresholds.zero_area * extent**2)


def drop_duplicates(faces: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Mask keeping the first of the faces that use the same three vertices (any order)."""
    first, _ = _unique_rows(np.sort(faces, axis=1))
    keep = np.zeros(faces.shape[0], dtype=bool)
    keep[first] = True
    return keep


def edge_defects(faces: NDArray[np.int64]) -> tuple[int, int]:
    """``(boundary or non-manifold edges, inconsistently oriented edges)``.

    A closed, consistently oriented surface uses every directed edge exactly
    once and its reverse exactly once.
    """
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    n = int(faces.max()) + 1
    key = directed[:, 0] * n + directed[:, 1]
    rev = directed[:, 1] * n + directed[:, 0]
    uniq, counts = np.unique(key, return_counts=True)
    repeated = int((counts > 1).sum())
    unmatched = int((~np.isin(rev, uniq)).sum())
    return unmatched, repeated


def signed_volume(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> float:
    """Volume enclosed by a closed mesh, negative when its faces point inwards."""
    local = vertices - vertices.mean(axis=0)
    a, b, c = local[faces[:, 0]], local[faces[:, 1]], local[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def orient(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> tuple[NDArray[np.int64], bool]:
    """Turn a closed, consistently oriented mesh outwards (positive volume)."""
    boundary, inconsistent = edge_defects(faces)
    if boundary or inconsistent or signed_volume(vertices, faces) >= 0:
        return faces, False
    return faces[:, [0, 2, 1]], True
