"""Reading models: files, in-memory bytes with a declared format, arrays.

One loader table, :data:`LOADERS`, joins each format of
:data:`pimech.formats.MODEL_FORMATS` with the reader its family registers
(``meshes``, ``clouds``, ``gltf``), the way trimesh's ``exchange`` modules
register theirs. Everything else — the list of formats in error messages, the
CLI's help, the HTTP media types and the OpenAPI enum — is built from that
table of formats.

Meshes: PLY (ascii/binary), OBJ, STL (ascii/binary), OFF, GLB/glTF (a scene is
flattened into one mesh, node transforms applied). Point clouds: PLY without
faces, PCD, XYZ, ``.npy`` of shape (n, 3). With positions and triangles comes
the colour a mesh carries (:mod:`pimech.appearance`); the files it refers to
(an OBJ's MTL and texture, a PLY's ``TextureFile``) are read from beside a
model file, or given as ``assets`` with bytes (:mod:`.assets`). A model whose
texture is missing still loads its geometry, with the problem recorded
(``Geometry.appearance_problem``). Every loaded model is validated and
normalised by :func:`pimech.geometry.make_geometry` (welded, cleaned, oriented).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError, GeometryError
from ..files import read_regular
from ..formats import FORMATS, MEDIA_TYPES, MESH_FORMATS, MODEL_FORMATS
from ..geometry import Geometry, make_geometry
from . import clouds, gltf, meshes, off
from ._format import FileFormat, RawModel
from .admission import ADMISSIONS
from .assets import Assets, gather

_READERS = {**meshes.READERS, **off.READERS, **gltf.READERS, **clouds.READERS}
if set(_READERS) != set(MODEL_FORMATS) or set(ADMISSIONS) != set(MODEL_FORMATS):  # a format without its reader
    raise TypeError(f"readers {sorted(_READERS)} and admissions {sorted(ADMISSIONS)} do not match the formats "
                    f"{sorted(MODEL_FORMATS)}")
#: Every readable format, by lower-case file suffix, with its reader.
LOADERS: dict[str, FileFormat] = {
    name: FileFormat(fmt.name, fmt.description, fmt.holds, fmt.media_types, _READERS[name], ADMISSIONS[name])
    for name, fmt in MODEL_FORMATS.items()}

#: Refuse files larger than this before reading them (2 GiB).
MAX_FILE_BYTES = 2 * 1024**3

__all__ = [
    "FORMATS",
    "LOADERS",
    "MAX_FILE_BYTES",
    "MEDIA_TYPES",
    "MESH_FORMATS",
    "Assets",
    "FileFormat",
    "RawModel",
    "format_of",
    "gather",
    "load",
    "load_bytes",
    "read_file",
]


def _unsupported(where: str, fmt: str) -> FormatError:
    return FormatError(where, f"unsupported format {fmt or '(no suffix)'!r}; supported: {', '.join(FORMATS)}")


def format_of(name: str, where: str | None = None) -> str:
    """The format of a file name from its suffix, e.g. ``"model.PLY" -> "ply"``."""
    suffix = Path(name).suffix.lower().lstrip(".")
    if suffix not in LOADERS:
        raise _unsupported(where or name, suffix)
    return suffix


def read_file(path: str | os.PathLike[str], limit: int = MAX_FILE_BYTES, where: str | None = None,
              error: type[GeometryError] | Any = GeometryError) -> bytes:
    """The bytes of a regular model file of at most ``limit`` bytes (:func:`pimech.files.read_regular`)."""
    return read_regular(path, limit, where, error)


def load(source: Any, format: str | None = None, name: str | None = None,
         assets: Assets | dict[str, bytes] | None = None) -> Geometry:
    """Load, validate and normalise a model.

    Parameters
    ----------
    source : path, bytes, (n, 3) array, (vertices, faces) tuple, Geometry,
        trimesh.Trimesh / PointCloud or open3d TriangleMesh / PointCloud.
    format : str, optional
        One of :data:`FORMATS`; required for bytes, taken from the suffix for
        paths when omitted.
    name : str, optional
        Name used in error messages (default: the path, or ``<bytes>``).
    assets : Assets or dict of name to bytes, optional
        The files the model refers to (its MTL, its textures), for bytes;
        a model file's are read from its directory.

    Returns
    -------
    Geometry

    Raises
    ------
    GeometryError, FormatError
    """
    if isinstance(source, Geometry):
        return source
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        where = name or str(path)
        fmt = (format or format_of(path.name, where)).lower()
        data = read_file(path, where=where)
        return load_bytes(data, fmt, where, gather(data, fmt, path.parent))
    if isinstance(source, (bytes, bytearray, memoryview)):
        if format is None:
            raise FormatError(name or "<bytes>", "bytes need a declared format")
        return load_bytes(bytes(source), format.lower(), name or "<bytes>", assets)
    where = name or "<array>"
    if isinstance(source, tuple) and len(source) == 2:
        return make_geometry(source[0], source[1], where)
    if hasattr(source, "vertices") and hasattr(source, "faces"):  # trimesh.Trimesh
        return make_geometry(np.asarray(source.vertices), np.asarray(source.faces), where)
    if hasattr(source, "triangles") and hasattr(source, "vertices"):  # open3d TriangleMesh
        return make_geometry(np.asarray(source.vertices), np.asarray(source.triangles), where)
    if hasattr(source, "points"):  # open3d / trimesh point clouds
        return make_geometry(np.asarray(source.points), None, where)
    return make_geometry(source, None, where)


def load_bytes(data: bytes, format: str, name: str = "<bytes>",
               assets: Assets | dict[str, bytes] | None = None) -> Geometry:
    """Load a model from the bytes of a file in ``format`` (see :data:`FORMATS`), with the
    files it refers to in ``assets``."""
    fmt = format.lower().lstrip(".")
    loader = LOADERS.get(fmt)
    if loader is None:
        raise _unsupported(name, fmt)
    if len(data) == 0:
        raise GeometryError(name, "file is empty")
    files = assets if isinstance(assets, Assets) else Assets(assets)
    loader.admit(data, name)  # before the reader allocates anything a header declares
    raw = loader.read(data, name, files)
    return make_geometry(raw.vertices, raw.faces, name, raw.appearance, raw.appearance_problem)
