"""The Object File Format reader: positions, polygons and their colours, in one pass over the text.

pimech reads OFF itself (trimesh reads no colour, and splits every number into
a Python string): each block of lines is parsed by numpy straight from its
text, so what the reader holds is a few bytes per byte of the file (the
counts are admitted first, :mod:`.admission`). Colours are per vertex
(``COFF``, or numbers after a vertex's coordinates) or per face (numbers after
a face's indices), 8-bit or in [0, 1]. Polygons are split into fans
``(v0, vk, vk+1)``, the triangles trimesh makes of them, so an OFF file's
object id is what it was when trimesh read it; each triangle takes its
polygon's colour.
"""

from __future__ import annotations

import re

import numpy as np
from numpy.typing import NDArray

from ..appearance import Appearance, from_face_colours, from_vertex_colours, is_uniform
from ..errors import GeometryError
from ._format import RawModel
from .assets import Assets

_COMMENT = re.compile(rb"#[^\n]*")


def _numbers(lines: list[bytes], where: str, what: str) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Every number of ``lines`` in one array, and how many each line holds."""
    counts = np.fromiter((len(line.split()) for line in lines), dtype=np.int64, count=len(lines))
    try:
        values = np.fromstring(b" ".join(lines), dtype=np.float64, sep=" ") if lines else np.zeros(0)
    except ValueError:  # a token that is no number
        values = np.zeros(0)
    if values.size != int(counts.sum()):
        raise GeometryError(where, f"OFF {what} hold a value that is not a number")
    return values, counts


def _rows(values: NDArray[np.float64], counts: NDArray[np.int64], width: int) -> NDArray[np.float64]:
    """Lines of ``width`` numbers as rows (all lines hold that many)."""
    return values.reshape(-1, width) if counts.size else np.zeros((0, width))


def _colour(columns: NDArray[np.float64]) -> NDArray[np.uint8]:
    """8-bit RGB from 3 or 4 colour columns: integers 0-255, or floats in [0, 1] (8-bit colours all 0 or
    1 would be black, which carries no appearance either way)."""
    scale = 255.0 if columns.size and columns.max() <= 1.0 else 1.0
    return np.clip(np.round(columns[:, :3] * scale), 0, 255).astype(np.uint8)


def _split(data: bytes, where: str) -> tuple[bytes, list[bytes]]:
    """The header keyword and the non-empty lines after it, comments removed."""
    text = _COMMENT.sub(b"", data)
    lines = [line.strip() for line in text.splitlines()]
    lines = [line for line in lines if line]
    if not lines or not lines[0].split()[0].upper().endswith(b"OFF"):
        raise GeometryError(where, "cannot parse OFF (no OFF header)")
    head = lines[0].split()
    if len(head) > 1:  # "OFF nv nf ne" on one line
        return head[0], [b" ".join(head[1:]), *lines[1:]]
    return head[0], lines[1:]


def read_off(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
    """An OFF mesh (or, without faces, a point cloud) with its vertex or face colours."""
    keyword, lines = _split(data, where)
    counts = lines[0].split() if lines else []
    if len(counts) < 2 or not all(c.isdigit() for c in counts[:2]):
        raise GeometryError(where, "cannot parse OFF (no vertex and face counts)")
    nv, nf = int(counts[0]), int(counts[1])
    vertex_lines, face_lines = lines[1: 1 + nv], lines[1 + nv: 1 + nv + nf]
    if len(vertex_lines) < nv or len(face_lines) < nf:
        raise GeometryError(where, f"declares {nv} vertices and {nf} faces, {len(vertex_lines)} and "
                                   f"{len(face_lines)} could be read (truncated)")
    values, per_line = _numbers(vertex_lines, where, "vertices")
    if per_line.size and (per_line.min() < 3 or per_line.min() != per_line.max()):
        raise GeometryError(where, "OFF vertices hold different numbers of values, or fewer than 3")
    rows = _rows(values, per_line, int(per_line[0]) if per_line.size else 3)
    vertices = np.ascontiguousarray(rows[:, :3])
    faces, polygon_of, face_colour = _faces(face_lines, nv, where)
    if faces.shape[0] == 0:
        if nf == 0:
            return RawModel(vertices, None)
        raise GeometryError(where, "OFF file contains no faces")
    appearance: Appearance | None = None
    after = rows[:, 6:] if b"N" in keyword.upper() else rows[:, 3:]  # NOFF: normals come first
    if after.shape[1] in (3, 4):
        appearance = from_vertex_colours(_colour(after), faces)
    elif face_colour is not None:
        appearance = from_face_colours(face_colour[polygon_of])
    return RawModel(vertices, faces, None if appearance is None or is_uniform(appearance) else appearance)


def _faces(lines: list[bytes], nv: int, where: str
           ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.uint8] | None]:
    """The triangles of the face lines, the polygon each comes from, and the polygons' colours."""
    values, per_line = _numbers(lines, where, "faces")
    starts = np.concatenate([[0], np.cumsum(per_line)[:-1]]).astype(np.int64) if per_line.size else per_line
    sizes = values[starts].astype(np.int64) if per_line.size else per_line
    extra = per_line - 1 - sizes
    if per_line.size and (sizes.min() < 1 or extra.min() < 0):
        raise GeometryError(where, "an OFF face holds fewer indices than it declares")
    fans = np.maximum(sizes - 2, 0)  # each polygon's triangles: (v0, vk, vk+1), k = 1 .. n-2
    polygon_of = np.repeat(np.arange(sizes.size), fans)
    k = np.arange(polygon_of.size) - np.repeat(np.cumsum(fans) - fans, fans) + 1
    first = starts[polygon_of] + 1
    index = np.stack([first, first + k, first + k + 1], axis=1)
    faces = values[index].astype(np.int64) if index.size else np.zeros((0, 3), dtype=np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= nv):
        raise GeometryError(where, f"an OFF face index is out of range: the file has {nv} vertices")
    if not per_line.size or extra.min() != extra.max() or int(extra[0]) not in (3, 4):
        return faces, polygon_of, None
    colour_at = (starts + 1 + sizes)[:, None] + np.arange(int(extra[0]))
    return faces, polygon_of, _colour(values[colour_at])


#: This family's reader (:data:`pimech.formats.MODEL_FORMATS`).
READERS = {"off": read_off}
