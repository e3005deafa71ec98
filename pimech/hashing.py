"""Object ids: content hashes, stable across processes, machines and formats."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from .geometry import Geometry

#: Bump when a change alters any number in a report: it invalidates caches.
ALGORITHM_VERSION = "pimech-1"


def object_id(geometry: Geometry, options: dict[str, Any]) -> str:
    """SHA-256 of the normalised geometry, the options and the algorithm version.

    Geometry is hashed after validation (float64 little-endian vertices, int64
    little-endian faces, degenerate faces dropped), so the same model read from
    PLY or OBJ gets the same id. Returns 32 hex digits (128 bits).
    """
    h = hashlib.sha256()
    h.update(ALGORITHM_VERSION.encode())
    h.update(json.dumps(options, sort_keys=True, separators=(",", ":")).encode())
    h.update(geometry.kind.encode())
    h.update(np.ascontiguousarray(geometry.all_vertices, dtype="<f8").tobytes())
    if geometry.faces is not None:
        h.update(b"faces")
        h.update(np.ascontiguousarray(geometry.faces, dtype="<i8").tobytes())
    return h.hexdigest()[:32]
