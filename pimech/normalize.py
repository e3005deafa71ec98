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
    """``(first index of each distinct row, inverse)`` for an ``(n, k)`` int64 array.

    One lexicographic sort and a comparison of neighbours (numpy's ``unique``
    on rows hashes or sorts byte strings, several times slower at 10⁶ rows).
    """
    order = np.lexsort(keys.T[::-1])
    ordered = keys[order]
    new = np.empty(len(order), dtype=bool)
    new[:1] = True
    new[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    group = np.cumsum(new) - 1
    inverse = np.empty(len(order), dtype=np.int64)
    inverse[order] = group
    # The first occurrence (in input order) of each group: the smallest index
    # among its members (lexsort is stable, so that is its first member).
    return order[new], inverse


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
    once and its reverse exactly once: the sorted directed edges then equal
    the sorted reversed ones.
    """
    n = int(faces.max()) + 1
    a = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    b = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    key = np.sort(a * n + b)
    rev = np.sort(b * n + a)
    repeated = int(np.count_nonzero(key[1:] == key[:-1]))
    if repeated == 0 and np.array_equal(key, rev):
        return 0, 0
    where = np.minimum(np.searchsorted(key, rev), len(key) - 1)
    unmatched = int(np.count_nonzero(key[where] != rev))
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
