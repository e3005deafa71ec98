"""Mesh readers through trimesh: PLY, OBJ, STL, OFF.

PLY, OBJ and OFF files without faces are read as point clouds. Only positions
and triangles are read (``process=False``: pimech welds and cleans the mesh
itself, see :mod:`pimech.normalize`); materials and textures are skipped.
"""

from __future__ import annotations

import io
import re
from typing import Any

import numpy as np

from ..errors import GeometryError
from ._format import RawModel

#: An OBJ face index with this many digits does not fit an int64.
_HUGE_OBJ_INDEX = re.compile(rb"^f[ \t][^\n]*?(?<![\d.])-?\d{19,}", re.MULTILINE)


def _read(data: bytes, fmt: str, where: str) -> RawModel:
    import trimesh

    if fmt == "obj" and _HUGE_OBJ_INDEX.search(data):
        raise GeometryError(where, "an OBJ face index is out of range (more than 18 digits)")
    kwargs: dict[str, Any] = {"file_type": fmt, "process": False}
    if fmt == "obj":
        kwargs["skip_materials"] = True
    try:
        loaded = trimesh.load(io.BytesIO(data), **kwargs)
    except RecursionError:
        raise GeometryError(where, f"cannot parse {fmt.upper()} (nested too deeply)") from None
    except Exception as exc:  # parsers raise anything from IndexError to KeyError
        text = str(exc).strip()
        detail = text.splitlines()[0][:120] if text else type(exc).__name__
        raise GeometryError(where, f"cannot parse {fmt.upper()} ({detail})") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = list(loaded.geometry.values())  # OBJ groups: no node transforms to apply
        meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        clouds = [g for g in geoms if isinstance(g, trimesh.PointCloud)]
        if meshes:
            loaded = trimesh.util.concatenate(meshes)
        elif clouds:
            loaded = clouds[0]
        else:
            raise GeometryError(where, f"{fmt.upper()} file contains no geometry")
    if isinstance(loaded, trimesh.PointCloud):
        return np.asarray(loaded.vertices, dtype=np.float64), None
    if not isinstance(loaded, trimesh.Trimesh):
        raise GeometryError(where, f"{fmt.upper()} file contains no geometry")
    faces = np.asarray(loaded.faces, dtype=np.int64)
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if faces.size == 0:
        if fmt in ("ply", "obj", "off") and vertices.shape[0] > 0:
            return vertices, None
        raise GeometryError(where, f"{fmt.upper()} file contains no faces")
    _check_declared_counts(data, fmt, where, vertices.shape[0])
    return vertices, faces


def _check_declared_counts(data: bytes, fmt: str, where: str, nv: int) -> None:
    """Catch truncated PLY/STL files that a lenient parser read short."""
    if fmt == "ply":
        head = data[: data.find(b"end_header")].decode("ascii", "replace")
        for line in head.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[0] == "element" and parts[1] == "vertex" and parts[2].isdigit():
                if int(parts[2]) != nv:
                    raise GeometryError(where, f"declares {parts[2]} vertices, {nv} could be read")
    elif fmt == "stl" and data[:5].lower() != b"solid" and len(data) >= 84:
        declared = int(np.frombuffer(data[80:84], dtype="<u4")[0])
        if len(data) < 84 + 50 * declared:
            raise GeometryError(
                where, f"declares {declared} triangles but holds {(len(data) - 84) // 50} (truncated)"
            )


def _reader(fmt: str):
    def read(data: bytes, where: str) -> RawModel:
        return _read(data, fmt, where)

    read.__name__ = f"read_{fmt}"
    return read


#: This family's readers, by format (:data:`pimech.formats.MODEL_FORMATS`).
READERS = {fmt: _reader(fmt) for fmt in ("ply", "obj", "stl", "off")}
