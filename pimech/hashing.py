"""Object ids: content hashes, stable across processes, machines and formats.

**Same geometry.** Two models have the same id when, after loading (welding
coincident vertices, dropping degenerate and duplicate faces, orienting a
closed mesh outwards), they hold the same triangles — in any order, with any
vertex numbering and any starting corner (the orientation kept) — with
coordinates equal in single precision. So a mesh saved as PLY, STL (a
triangle soup), OBJ or OFF by the same exporter, or re-indexed, has one id;
moving a vertex by more than float32 resolves (~6e-8 of its magnitude) is
another geometry. A point cloud is the set of its points in single precision (with, in the
appearance convention, each point's 8-bit colour).
The options that change the result, and the algorithm version, are hashed too.

**Same colour.** In the appearance convention the colour is part of the
object: each face's corner colours (8-bit) or texture coordinates (single
precision), in the canonical face order and from the canonical first corner,
and the texture's decoded pixels are hashed as well. The same triangles
coloured otherwise are another object; in the geometry convention they are
the same one.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import Geometry
from .thresholds import ALGORITHM_VERSION

__all__ = ["ALGORITHM_VERSION", "object_id"]


def _byte_order(rows: NDArray[Any]) -> NDArray[np.int64]:
    """A canonical order of equal-length rows: by their bytes."""
    rows = np.ascontiguousarray(rows)
    view = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).reshape(-1)
    return np.argsort(view, kind="stable")


def _canonical_points(points: NDArray[np.float64]) -> NDArray[np.float32]:
    single = np.ascontiguousarray(points, dtype="<f4")
    return single[_byte_order(single)]


def _canonical_coloured_points(points: NDArray[np.float64], colours: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Each point's single-precision coordinates and its 8-bit colour, as rows in canonical order."""
    single = np.ascontiguousarray(points, dtype="<f4").view(np.uint8).reshape(points.shape[0], 12)
    rows = np.ascontiguousarray(np.concatenate([single, colours.reshape(points.shape[0], 3)], axis=1))
    return rows[_byte_order(rows)]


def _canonical_mesh(vertices: NDArray[np.float64], faces: NDArray[np.int64]
                    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Canonical vertices and faces, and how the faces were reordered: ``(vertices, faces, face
    order, corner columns)``, so that corner data follows (``data[order][rows, cols[order]]``)."""
    single = np.ascontiguousarray(vertices, dtype="<f4")
    order = _byte_order(single)
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    tri = rank[faces]
    # Start every face at its lowest-ranked corner, keeping the cyclic order.
    shift = np.argmin(tri, axis=1)
    cols = (shift[:, None] + np.arange(3)[None, :]) % 3
    tri = np.take_along_axis(tri, cols, axis=1).astype("<i8")
    face_order = _byte_order(tri)
    return single[order], tri[face_order], face_order, cols


#: What an object id looks like (the HTTP path parameter's pattern).
OBJECT_ID_PATTERN = "^[0-9a-f]{32}$"


def object_id(geometry: Geometry, options: dict[str, Any]) -> str:
    """SHA-256 of the canonical geometry, the options and the algorithm version.

    Returns 32 hex digits (128 bits).
    """
    h = hashlib.sha256()
    h.update(ALGORITHM_VERSION.encode())
    h.update(json.dumps(options, sort_keys=True, separators=(",", ":")).encode())
    h.update(geometry.kind.encode())
    coloured = geometry.appearance is not None and options.get("convention") == "appearance"
    if geometry.faces is None and coloured:
        assert geometry.appearance is not None
        h.update(b"coloured points")
        h.update(_canonical_coloured_points(geometry.vertices, geometry.appearance.corner_key()).tobytes())
    elif geometry.faces is None:
        h.update(_canonical_points(geometry.vertices).tobytes())
    else:
        vertices, faces, face_order, cols = _canonical_mesh(geometry.vertices, geometry.faces)
        h.update(vertices.tobytes())
        h.update(b"faces")
        h.update(faces.tobytes())
        if coloured:
            assert geometry.appearance is not None
            corners = geometry.appearance.corner_key()[face_order]
            h.update(b"appearance")
            h.update(geometry.appearance.identity())
            h.update(np.take_along_axis(corners, cols[face_order][:, :, None], axis=1).tobytes())
        if options.get("inertia") == "vertices" and geometry.input_vertices is not None:
            h.update(b"all vertices")  # the paper's point set counts unreferenced vertices too
            h.update(_canonical_points(geometry.input_vertices).tobytes())
    return h.hexdigest()[:32]
