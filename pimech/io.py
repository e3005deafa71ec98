"""Reading models: files, in-memory bytes with a declared format, arrays.

Meshes: PLY (ascii/binary), OBJ, STL (ascii/binary), OFF, GLB/glTF (a scene is
flattened into one mesh, node transforms applied). Point clouds: PLY without
faces, PCD, XYZ, ``.npy`` of shape (n, 3). Only positions and triangles are
read: materials and textures are skipped, so a model whose texture image is
missing, or a machine without an image library, still loads its geometry.
"""

from __future__ import annotations

import io
import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError, GeometryError
from .geometry import Geometry, make_geometry

#: Formats pimech reads, by lower-case file suffix.
FORMATS: tuple[str, ...] = ("ply", "obj", "stl", "off", "glb", "gltf", "pcd", "xyz", "npy")
MESH_FORMATS = ("ply", "obj", "stl", "off", "glb", "gltf")

#: Refuse files larger than this before parsing (2 GiB).
MAX_FILE_BYTES = 2 * 1024**3


def format_of(name: str, where: str | None = None) -> str:
    """The format of a file name from its suffix, e.g. ``"model.PLY" -> "ply"``."""
    suffix = Path(name).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise FormatError(
            where or name, f"unsupported format {suffix or '(no suffix)'!r}; supported: {', '.join(FORMATS)}"
        )
    return suffix


def load(source: Any, format: str | None = None, name: str | None = None) -> Geometry:
    """Load and validate a model.

    Parameters
    ----------
    source : path, bytes, (n, 3) array, (vertices, faces) tuple, Geometry,
        trimesh.Trimesh / PointCloud or open3d TriangleMesh / PointCloud.
    format : str, optional
        One of :data:`FORMATS`; required for bytes, taken from the suffix for
        paths when omitted.
    name : str, optional
        Name used in error messages (default: the path, or ``<bytes>``).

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
        try:
            size = path.stat().st_size
        except OSError as exc:
            raise GeometryError(where, f"cannot read file ({exc.strerror or exc})") from None
        if size > MAX_FILE_BYTES:
            raise GeometryError(where, f"file of {size} bytes exceeds {MAX_FILE_BYTES}")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise GeometryError(where, f"cannot read file ({exc.strerror or exc})") from None
        return load_bytes(data, fmt, where)
    if isinstance(source, (bytes, bytearray, memoryview)):
        if format is None:
            raise FormatError(name or "<bytes>", "bytes need a declared format")
        return load_bytes(bytes(source), format.lower(), name or "<bytes>")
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


def load_bytes(data: bytes, format: str, name: str = "<bytes>") -> Geometry:
    """Load a model from the bytes of a file in ``format`` (see :data:`FORMATS`)."""
    fmt = format.lower().lstrip(".")
    if fmt not in FORMATS:
        raise FormatError(name, f"unsupported format {fmt!r}; supported: {', '.join(FORMATS)}")
    if len(data) == 0:
        raise GeometryError(name, "file is empty")
    if fmt == "npy":
        return _load_npy(data, name)
    if fmt == "xyz":
        return _load_xyz(data, name)
    if fmt == "pcd":
        return _load_pcd(data, name)
    return _load_trimesh(data, fmt, name)


def _load_npy(data: bytes, name: str) -> Geometry:
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise GeometryError(name, f"not a valid .npy array ({exc})") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 2 or arr.shape[1] != 3:
        shape = getattr(arr, "shape", None)
        raise GeometryError(name, f".npy array has shape {shape}, expected (n, 3)")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise GeometryError(name, f".npy array has dtype {arr.dtype}, expected real numbers")
    return make_geometry(arr, None, name)


def _load_xyz(data: bytes, name: str) -> Geometry:
    rows = []
    for lineno, raw in enumerate(data.decode("utf-8", "replace").splitlines(), start=1):
        line = raw.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 3:
            raise GeometryError(name, f"line {lineno} has {len(parts)} values, expected x y z")
        try:
            rows.append((float(parts[0]), float(parts[1]), float(parts[2])))
        except ValueError:
            raise GeometryError(name, f"line {lineno} is not numeric: {raw.strip()[:40]!r}") from None
    if not rows:
        raise GeometryError(name, "no points")
    return make_geometry(np.array(rows, dtype=np.float64), None, name)


def _load_pcd(data: bytes, name: str) -> Geometry:
    if not data.lstrip().startswith((b"#", b"VERSION", b"FIELDS")):
        raise GeometryError(name, "not a PCD file (no PCD header)")
    import open3d as o3d

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "cloud.pcd")
        with open(path, "wb") as fh:
            fh.write(data)
        cloud = o3d.io.read_point_cloud(path, format="pcd")  # type: ignore[arg-type]
    points = np.asarray(cloud.points)
    if points.shape[0] == 0:
        raise GeometryError(name, "no points could be read (empty or truncated PCD)")
    return make_geometry(points, None, name)


def _load_trimesh(data: bytes, fmt: str, name: str) -> Geometry:
    import trimesh

    kwargs: dict[str, Any] = {"file_type": fmt, "process": False}
    if fmt == "obj":
        kwargs["skip_materials"] = True
    # trimesh logs texture and material problems; they are not ours to report.
    logging.getLogger("trimesh").setLevel(logging.ERROR)
    try:
        loaded = trimesh.load(io.BytesIO(data), **kwargs)
    except Exception as exc:  # parsers raise anything from IndexError to KeyError
        detail = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise GeometryError(name, f"cannot parse {fmt.upper()} ({detail})") from None

    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        clouds = [g for g in loaded.dump() if isinstance(g, trimesh.PointCloud)]
        if meshes:
            loaded = trimesh.util.concatenate(meshes)
        elif clouds:
            loaded = clouds[0]
        else:
            raise GeometryError(name, f"{fmt.upper()} file contains no geometry")
    if isinstance(loaded, trimesh.PointCloud):
        return make_geometry(np.asarray(loaded.vertices), None, name)
    if isinstance(loaded, trimesh.Trimesh):
        faces = np.asarray(loaded.faces)
        vertices = np.asarray(loaded.vertices)
        if faces.size == 0:
            if fmt in ("ply", "obj", "off") and vertices.shape[0] > 0:
                return make_geometry(vertices, None, name)
            raise GeometryError(name, f"{fmt.upper()} file contains no faces")
        _check_declared_counts(data, fmt, name, vertices.shape[0], faces.shape[0])
        return make_geometry(vertices, faces, name)
    raise GeometryError(name, f"{fmt.upper()} file contains no geometry")


def _check_declared_counts(data: bytes, fmt: str, name: str, nv: int, nf: int) -> None:
    """Catch truncated PLY/OFF files that a lenient parser read short."""
    if fmt == "ply":
        head = data[: data.find(b"end_header")].decode("ascii", "replace")
        for line in head.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[0] == "element" and parts[1] == "vertex":
                if int(parts[2]) != nv:
                    raise GeometryError(name, f"declares {parts[2]} vertices, {nv} could be read")
    elif fmt == "stl" and data[:5].lower() != b"solid" and len(data) >= 84:
        declared = int(np.frombuffer(data[80:84], dtype="<u4")[0])
        if len(data) < 84 + 50 * declared:
            raise GeometryError(
                name, f"declares {declared} triangles but holds {(len(data) - 84) // 50} (truncated)"
            )
