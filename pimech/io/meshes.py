"""Mesh readers through trimesh: PLY, OBJ, STL (OFF has its own, :mod:`.off`).

PLY and OBJ files without faces are read as point clouds. Positions and
triangles are read with ``process=False`` (pimech welds and cleans the mesh
itself, see :mod:`pimech.normalize`), and with them the colour the file
carries (:mod:`pimech.appearance`): vertex or face colours (PLY), or a
texture with per-vertex texture coordinates (OBJ with its MTL, BOP's PLY
with ``comment TextureFile``), its files asked of :class:`.assets.Assets`.
A texture that cannot be had leaves the geometry and a problem that names
the file (``RawModel.appearance_problem``).
"""

from __future__ import annotations

import io
import re
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..appearance import (
    Appearance,
    UnreadableTexture,
    concatenate,
    from_face_colours,
    from_uv,
    from_vertex_colours,
    is_uniform,
    point_colour_or_none,
    texture_of_image,
    white,
)
from ..errors import GeometryError, PimechWarning
from ._format import RawModel
from .assets import (
    Assets,
    clean_name,
    defined_materials,
    material_references,
    references,
    rename_materials,
    used_materials,
)

#: An OBJ face index with this many digits does not fit an int64.
_HUGE_OBJ_INDEX = re.compile(rb"^f[ \t][^\n]*?(?<![\d.])-?\d{19,}", re.MULTILINE)


def _parse(data: bytes, fmt: str, where: str, assets: Assets, named: list[str]) -> Any:
    """trimesh's reading of the file, asking ``assets`` for the files it ``named``."""
    import trimesh

    kwargs: dict[str, Any] = {"file_type": fmt, "process": False}
    if named:
        kwargs["resolver"] = assets.trimesh_resolver()
    else:
        kwargs["skip_materials"] = True
    try:
        return trimesh.load(io.BytesIO(data), **kwargs)
    except RecursionError:
        raise GeometryError(where, f"cannot parse {fmt.upper()} (nested too deeply)") from None
    except MemoryError:  # a memory ceiling, not a malformed file
        raise
    except Exception as exc:  # parsers raise anything from IndexError to KeyError
        text = str(exc).strip()
        detail = text.splitlines()[0][:120] if text else type(exc).__name__
        raise GeometryError(where, f"cannot parse {fmt.upper()} ({detail})") from None


def _read(data: bytes, fmt: str, where: str, assets: Assets | None) -> RawModel:
    import trimesh

    if fmt == "obj" and _HUGE_OBJ_INDEX.search(data):
        raise GeometryError(where, "an OBJ face index is out of range (more than 18 digits)")
    assets = assets or Assets()
    named = references(data, fmt)
    data, material_problem = _materials(data, where, assets, named) if fmt == "obj" else (data, None)
    loaded = _parse(data, fmt, where, assets, named)
    parts = [loaded]
    if isinstance(loaded, trimesh.Scene):
        geoms = list(loaded.geometry.values())  # OBJ groups: no node transforms to apply
        parts = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        clouds = [g for g in geoms if isinstance(g, trimesh.PointCloud)]
        if not parts and not clouds:
            raise GeometryError(where, f"{fmt.upper()} file contains no geometry")
        loaded = parts[0] if parts else clouds[0]
    if isinstance(loaded, trimesh.PointCloud):
        points = np.asarray(loaded.vertices, dtype=np.float64)
        return RawModel(points, None, point_colour_or_none(np.asarray(loaded.colors), len(points)))
    if not isinstance(loaded, trimesh.Trimesh):
        raise GeometryError(where, f"{fmt.upper()} file contains no geometry")
    vertices = np.concatenate([np.asarray(p.vertices, dtype=np.float64) for p in parts])
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    faces = np.concatenate([np.asarray(p.faces, dtype=np.int64) + o for p, o in zip(parts, offsets, strict=False)])
    if faces.size == 0:
        if fmt in ("ply", "obj") and vertices.shape[0] > 0:
            return RawModel(vertices, None)
        raise GeometryError(where, f"{fmt.upper()} file contains no faces")
    _check_declared_counts(data, fmt, where, vertices.shape[0])
    _check_indices(faces, vertices.shape[0], where)  # before colours are gathered by vertex
    assets.check(where)
    if material_problem is not None:  # trimesh's placeholder stands for what is missing: not a colour
        return RawModel(vertices, faces, None, material_problem)
    appearance, problem = _colour(data, fmt, where, faces, parts, _textures(fmt, named, assets), assets)
    return RawModel(vertices, faces, appearance, problem)


def _colour(data: bytes, fmt: str, where: str, faces: NDArray[np.int64], parts: list[Any], textures: list[str],
            assets: Assets) -> tuple[Appearance | None, str | None]:
    """The colour of the model's ``parts`` (in the order of ``faces``), and why colour it refers to (the
    ``textures`` it names) could not be had."""
    images = ", ".join(textures) or "texture"  # what a message calls the texture
    materials = fmt == "obj" and all(assets.used.get(clean_name(n) or n) is not None for n in textures)
    try:
        found = [_appearance(p, where, images, materials) for p in parts]
    except UnreadableTexture as exc:
        return None, exc.what
    problem = "; ".join(assets.problems) or None
    if textures and any(f is None for f in found):
        problem = problem or f"refers to {', '.join(repr(n) for n in textures)}, but its texture could not be read"
    if all(f is None for f in found) or (problem and any(f is None for f in found)):
        return None, problem
    appearance = concatenate([f if f is not None else white(len(p.faces)) for f, p in zip(found, parts, strict=True)])
    return (None if is_uniform(appearance) else appearance), problem


def _materials(data: bytes, where: str, assets: Assets, libraries: list[str]) -> tuple[bytes, str | None]:
    """An OBJ file whose faces use materials its MTL files define, and why its colour cannot be had.

    A ``usemtl`` that names no material is named in a warning; where the MTL files define exactly one
    material, the faces take it (as viewers do), else the model carries no colour (``problem``).
    """
    used = used_materials(data)
    defined = [m for name in libraries for m in defined_materials(assets.get(name) or b"")]
    unknown = [m for m in used if m not in defined]
    if not unknown or not defined:
        return data, None
    names = ", ".join(repr(m) for m in unknown[:3])
    if len(set(defined)) == 1:
        warnings.warn(PimechWarning(f"{where}: uses material {names}, which its MTL files do not define; "
                                    f"their one material {defined[0]!r} is used"), stacklevel=2)
        return rename_materials(data, defined[0]), None
    return data, f"uses material {names}, which its MTL files do not define"


def _appearance(mesh: Any, where: str, images: str, materials: bool) -> Appearance | None:
    """The colour of one loaded trimesh (``None``: it carries none, or its texture could not be read);
    with ``materials`` (an OBJ whose textures were all read), a material without an image colours
    its part with its diffuse colour (the MTL's ``Kd``)."""
    visual = mesh.visual
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if visual.kind == "texture":
        material = getattr(visual, "material", None)
        image = getattr(material, "image", None)
        uv = getattr(visual, "uv", None)
        diffuse = getattr(material, "diffuse", None)
        if image is None and materials and diffuse is not None:
            return from_face_colours(np.repeat(np.asarray(diffuse)[None, :3], len(faces), axis=0))
        if image is None or uv is None or len(uv) != len(mesh.vertices):
            return None
        # The texture alone, as most renderers show it: an MTL's Kd beside a map_Kd is often an
        # exporter's default (0.8 grey), and a PLY's material holds trimesh's default, not the file's.
        name = getattr(image, "filename", "") or images
        return from_uv(np.asarray(uv, dtype=np.float64), faces, texture_of_image(image, name, where))
    if visual.kind == "vertex":
        return from_vertex_colours(np.asarray(visual.vertex_colors), faces)
    if visual.kind == "face" and len(visual.face_colors) == len(faces):
        return from_face_colours(np.asarray(visual.face_colors))
    return None


def _textures(fmt: str, named: list[str], assets: Assets) -> list[str]:
    """The texture images a model names: an OBJ through its MTL files (one without ``map_Kd`` names
    none: its colours are the materials'), a PLY itself."""
    if fmt != "obj":
        return named
    mtl = [k for k, v in assets.used.items() if v is not None and k.lower().endswith(".mtl")]
    return [n for k in mtl for n in material_references(assets.used[k] or b"")]


def _check_declared_counts(data: bytes, fmt: str, where: str, nv: int) -> None:
    """Catch truncated PLY files that a lenient parser read short (STL's count is admitted before
    parsing, :mod:`.admission`)."""
    if fmt == "ply":
        head = data[: data.find(b"end_header")].decode("ascii", "replace")
        for line in head.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[0] == "element" and parts[1] == "vertex" and parts[2].isdigit():
                if int(parts[2]) != nv:
                    raise GeometryError(where, f"declares {parts[2]} vertices, {nv} could be read")


def _check_indices(faces: NDArray[np.int64], count: int, where: str) -> None:
    if faces.size and (int(faces.min()) < 0 or int(faces.max()) >= count):
        bad = int(faces.max()) if int(faces.max()) >= count else int(faces.min())
        raise GeometryError(where, f"a face index ({bad}) is out of range: the file has {count} vertices")


def _reader(fmt: str):
    def read(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
        return _read(data, fmt, where, assets)

    read.__name__ = f"read_{fmt}"
    return read


#: This family's readers, by format (:data:`pimech.formats.MODEL_FORMATS`).
READERS = {fmt: _reader(fmt) for fmt in ("ply", "obj", "stl")}
