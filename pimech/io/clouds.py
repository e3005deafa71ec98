"""Point-cloud readers: NPY, XYZ, PCD.

A cloud's colour is read where the file carries one (:mod:`pimech.appearance`, one colour per
point): a PCD's ``rgb``/``rgba`` field, and an XYZ file's ``r g b`` columns after ``x y z``
(CloudCompare's XYZRGB) or after a normal (MeshLab's ``x y z nx ny nz r g b``), as 0-255 integers
or as fractions in [0, 1]. Columns that are neither (a normal has negative components over any
closed surface) are not colour.
"""

from __future__ import annotations

import io
import os
import tempfile
from typing import Any

import numpy as np

from .._open3d import load_open3d
from ..appearance import point_colour_or_none
from ..errors import GeometryError
from ._format import RawModel
from .assets import Assets

#: An NPY header may declare any shape; refuse before allocating beyond this.
MAX_NPY_POINTS = 50_000_000


def npy_header(data: bytes, where: str) -> tuple[tuple[int, ...], np.dtype[Any], int]:
    """``(shape, dtype, data offset)`` of an ``.npy`` file, read before any allocation.

    An NPY header may declare any shape, so callers check the size it
    implies against the bytes actually there before loading.
    """
    stream = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(stream)
        reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
        if version not in reader:
            raise ValueError(f"unsupported NPY version {version}")
        shape, _, dtype = reader[version](stream)
    except Exception as exc:  # numpy's header parser raises anything from TokenError to MemoryError
        raise GeometryError(where, f"not a valid .npy array ({str(exc)[:80]})") from None
    if dtype.hasobject:
        raise GeometryError(where, "not a valid .npy array (object arrays hold pickles)")
    expected = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if len(data) - stream.tell() < expected:
        raise GeometryError(where, f".npy array declares shape {shape} but the file holds fewer bytes")
    return tuple(shape), dtype, stream.tell()


def read_npy(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
    """An ``.npy`` array of shape ``(n, 3)`` and a real numeric dtype (no pickles)."""
    shape, dtype, _ = npy_header(data, where)
    if len(shape) != 2 or shape[1] != 3:
        raise GeometryError(where, f".npy array has shape {shape}, expected (n, 3)")
    if dtype.kind not in "iuf":
        raise GeometryError(where, f".npy array has dtype {dtype}, expected real numbers")
    if shape[0] > MAX_NPY_POINTS:
        raise GeometryError(where, f".npy array declares {shape[0]} points, more than {MAX_NPY_POINTS}")
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except MemoryError:  # a memory ceiling: the shape was admitted against the bytes present
        raise
    except Exception as exc:  # same parser as above
        raise GeometryError(where, f"not a valid .npy array ({exc})") from None
    return RawModel(np.asarray(arr, dtype=np.float64), None)


def read_xyz(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
    """Whitespace- or comma-separated ``x y z`` lines (``#`` comments), and their colour where the
    further columns carry one (module text)."""
    rows: list[tuple[float, ...]] = []
    for lineno, raw in enumerate(data.decode("utf-8", "replace").splitlines(), start=1):
        line = raw.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 3:
            raise GeometryError(where, f"line {lineno} has {len(parts)} values, expected x y z")
        try:
            rows.append((float(parts[0]), float(parts[1]), float(parts[2]), *_optional_numbers(parts[3:9])))
        except ValueError:
            raise GeometryError(where, f"line {lineno} is not numeric: {raw.strip()[:40]!r}") from None
    if not rows:
        raise GeometryError(where, "no points")
    width = min(len(r) for r in rows)
    if any(len(r) != width for r in rows):  # columns every line has (a copy only where some lack them)
        rows = [r[:width] for r in rows]
    table = np.array(rows, dtype=np.float64)
    return RawModel(table[:, :3], None, point_colour_or_none(_xyz_colours(table), len(table)))


def _optional_numbers(parts: list[str]) -> list[float]:
    """The columns after ``x y z`` as numbers, up to the first that is not one."""
    out: list[float] = []
    for p in parts:
        try:
            out.append(float(p))
        except ValueError:
            break
    return out


def _xyz_colours(table: np.ndarray) -> np.ndarray | None:
    """8-bit colours from the first of columns 4-6 or 7-9 that hold colour, or ``None``."""
    for start in (3, 6):
        if table.shape[1] < start + 3:
            return None
        c = table[:, start:start + 3]
        if not np.isfinite(c).all() or c.min() < 0.0 or c.max() > 255.0:
            continue
        if np.all(c == np.round(c)) and c.max() > 1.0:
            return c.astype(np.uint8)
        if c.max() <= 1.0:
            return np.round(c * 255.0).astype(np.uint8)
    return None


def read_pcd(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
    """PCD (ascii or binary), through Open3D."""
    if not data.lstrip().startswith((b"#", b"VERSION", b"FIELDS")):
        raise GeometryError(where, "not a PCD file (no PCD header)")
    o3d = load_open3d()

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "cloud.pcd")
        with open(path, "wb") as fh:
            fh.write(data)
        # Open3D's own warnings would go to stdout; what is wrong is said below, once, on stderr.
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.io.read_point_cloud(path, format="pcd")
    points = np.asarray(cloud.points)
    if points.shape[0] == 0:
        raise GeometryError(where, "no points could be read (empty or truncated PCD)")
    # Open3D unpacks a packed ``rgb`` field to fractions of 255.
    colours = np.round(np.asarray(cloud.colors) * 255.0).astype(np.uint8) if cloud.has_colors() else None
    return RawModel(np.asarray(points, dtype=np.float64), None, point_colour_or_none(colours, len(points)))


#: This family's readers, by format (:data:`pimech.formats.MODEL_FORMATS`).
READERS = {"pcd": read_pcd, "xyz": read_xyz, "npy": read_npy}
