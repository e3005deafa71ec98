"""The files a model refers to (an OBJ's MTL, a texture image), found and bounded.

A model file may name others: an OBJ its ``mtllib`` and, through it, its
``map_Kd`` images; BOP's PLY a ``comment TextureFile``; a glTF its image
URIs. :func:`references` lists them without parsing the model, and
:func:`gather` reads them from beside a model file (so that a batch job
ships them with the model's bytes and a cached report is found by the
content of every file it depends on). :class:`Assets` hands them to the
parser: those gathered, or those uploaded with the model. A missing or
unreadable file is recorded as a *problem* naming it (the model still has
its geometry); a name that leaves its directory, a file over
the size limits or an image over :data:`pimech.appearance.MAX_TEXTURE_PIXELS`
is *refused* — an error, whatever the convention: a few hundred kB of PNG
must not decode to gigabytes. Parsers swallow their resolvers' errors, so the
reader asks for both afterwards (:meth:`Assets.check`).
"""

from __future__ import annotations

import io
import json
import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any

from ..appearance import MAX_TEXTURE_PIXELS, texture_too_large
from ..errors import GeometryError
from ..files import read_regular

#: Every file a model refers to, and all of them together, at most this many bytes.
MAX_ASSET_BYTES = 256 * 1024**2
#: At most this many files with one model (an atlas of textures has a handful).
MAX_ASSETS = 32

_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]+?)[ \t]*$", re.MULTILINE)
_MAP = re.compile(rb"^[ \t]*map_Kd[ \t]+(?:-[a-z]+[ \t]+(?:[-\d.]+[ \t]+)*)*([^\r\n]+?)[ \t]*$", re.MULTILINE)
_USEMTL = re.compile(rb"^[ \t]*usemtl[ \t]+([^\r\n]+?)[ \t]*$", re.MULTILINE)
_NEWMTL = re.compile(rb"^[ \t]*newmtl[ \t]+([^\r\n]+?)[ \t]*$", re.MULTILINE)
_PLY_TEXTURE = re.compile(rb"^comment[ \t]+TextureFile[ \t]+([^\r\n]+?)[ \t]*$", re.MULTILINE)


def _names(pattern: re.Pattern[bytes], text: bytes) -> list[str]:
    return [m.group(1).decode("utf-8", "replace").strip() for m in pattern.finditer(text)]


def clean_name(name: str) -> str | None:
    """``name`` as a relative path inside its model's directory, or ``None`` if it leaves it."""
    posix = PurePosixPath(name.replace("\\", "/"))
    if posix.is_absolute() or ".." in posix.parts or not posix.parts:
        return None
    return str(PurePosixPath(*[p for p in posix.parts if p != "."]))


def references(data: bytes, fmt: str) -> list[str]:
    """The files the model refers to directly (an OBJ's MTL files, a PLY's texture, a glTF's images)."""
    if fmt == "obj":
        return _names(_MTLLIB, data)
    if fmt == "ply":
        end = data.find(b"end_header")
        return _names(_PLY_TEXTURE, data[: end if end >= 0 else 4096])
    if fmt in ("gltf", "glb"):
        return _gltf_images(data, fmt)
    return []


def _gltf_images(data: bytes, fmt: str) -> list[str]:
    """The image files a glTF names (not its data URIs or buffer views); none if it does not parse."""
    text = data
    if fmt == "glb":
        size = int.from_bytes(data[12:16], "little") if len(data) >= 20 else 0
        text = data[20: 20 + size]
    try:
        doc = json.loads(text)
        images = doc.get("images") or [] if isinstance(doc, dict) else []
        uris = [i.get("uri") for i in images if isinstance(i, dict)]
    except (ValueError, RecursionError, AttributeError):
        return []  # the reader says what is wrong with it
    return [u for u in uris if isinstance(u, str) and not u.startswith("data:")]


def gather(data: bytes, fmt: str, directory: str | os.PathLike[str]) -> dict[str, bytes]:
    """The files a model in ``directory`` refers to, and the files they refer to, by name.

    Missing files are left out (the reader names them); a file that is not a
    regular file, or past :data:`MAX_ASSET_BYTES` in all, is refused
    (:class:`~pimech.errors.GeometryError`). What a batch job ships with a model's bytes,
    and what its cache key covers.
    """
    found: dict[str, bytes] = {}
    total = 0
    pending = [(n, fmt == "obj") for n in references(data, fmt)]
    while pending:
        name, is_mtl = pending.pop(0)
        key = clean_name(name)
        path = None if key is None else Path(directory) / key
        if key is None or key in found or path is None or not path.is_file() or len(found) >= MAX_ASSETS:
            continue
        found[key] = read_regular(path, MAX_ASSET_BYTES - total, str(path))  # a FIFO or too much: refused
        total += len(found[key])
        if is_mtl:
            pending += [(n, False) for n in material_references(found[key])]
    return found


def missing(data: bytes, fmt: str, found: Mapping[str, bytes]) -> list[str]:
    """The files the model, and the MTL files among ``found``, refer to that ``found`` lacks (in the
    words of a reader's problem: what a cached report, found without parsing, still warns of)."""
    named = references(data, fmt) + [n for k, v in found.items() if k.lower().endswith(".mtl")
                                     for n in material_references(v)]
    keys = [clean_name(n) for n in named]
    return [f"refers to {k!r}, which is missing" for k in dict.fromkeys(keys) if k is not None and k not in found]


def material_references(data: bytes) -> list[str]:
    """The texture images an MTL file names."""
    return _names(_MAP, data)


def used_materials(data: bytes) -> list[str]:
    """The materials an OBJ file's faces use (``usemtl``), in order, each once."""
    return list(dict.fromkeys(_names(_USEMTL, data)))


def defined_materials(data: bytes) -> list[str]:
    """The materials an MTL file defines (``newmtl``)."""
    return _names(_NEWMTL, data)


def rename_materials(data: bytes, name: str) -> bytes:
    """An OBJ file whose every ``usemtl`` names ``name``."""
    return _USEMTL.sub(b"usemtl " + name.encode("utf-8"), data)


class Assets:
    """The files a model may refer to, by the name the model uses, handed out within the limits.

    Parameters
    ----------
    files : mapping of name to bytes, optional
        The files uploaded with a model, or those :func:`gather` read beside it.
    """

    def __init__(self, files: Mapping[str, bytes] | None = None) -> None:
        self.files = {clean_name(k) or k: bytes(v) for k, v in (files or {}).items()}
        self.problems: list[str] = []
        self.refused: list[str] = []
        self.used: dict[str, bytes | None] = {}
        self._total = sum(len(v) for v in self.files.values())

    def get(self, name: str) -> bytes | None:
        """The bytes of ``name``, or ``None`` (and a problem recorded)."""
        key = clean_name(name)
        if key is None:
            self._refuse(f"refers to {name!r}, outside its directory")
            return None
        if key in self.used:
            return self.used[key]
        data = self._read(key)
        if data is not None and not self.bounded(key, data):
            data = None
        self.used[key] = data
        return data

    def _read(self, key: str) -> bytes | None:
        if key in self.files:
            return self.files[key]
        self._problem(f"refers to {key!r}, which is missing")
        return None

    def bounded(self, key: str, data: bytes) -> bool:
        """Is ``data`` (named ``key``) within the limits? If not, a problem is recorded."""
        if self._total > MAX_ASSET_BYTES:
            self._refuse(f"the files it refers to exceed {MAX_ASSET_BYTES // 1024**2} MiB")
            return False
        size = image_size(data)
        refused = None if size is None else texture_too_large(size[0], size[1], key)
        if refused is not None:
            self._refuse(refused)
            return False
        return True

    def check(self, where: str) -> None:
        """Raise the first refusal (:class:`~pimech.errors.GeometryError`)."""
        if self.refused:
            raise GeometryError(where, self.refused[0])

    def _problem(self, text: str) -> None:
        if text not in self.problems:
            self.problems.append(text)

    def _refuse(self, text: str) -> None:
        if text not in self.refused:
            self.refused.append(text)

    def trimesh_resolver(self) -> Any:
        """This set of files as a trimesh resolver (the parsers' way to ask for a file)."""
        import trimesh.resolvers

        assets = self

        class _Resolver(trimesh.resolvers.Resolver):
            def __init__(self) -> None:
                pass

            def get(self, key: str) -> bytes | None:
                return assets.get(key)

            def write(self, name: str, data: Any) -> None:  # a reader never writes
                raise OSError("read-only")

            def namespaced(self, namespace: str) -> Any:
                return self

            def keys(self) -> Any:
                return iter(assets.files)

        return _Resolver()


def image_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from an image's header (nothing is decoded), or ``None`` if it is none."""
    if data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")  # IHDR
    if not data.startswith(b"\xff\xd8") and not (data[:4] == b"RIFF" and data[8:12] == b"WEBP"):
        return None  # PNG, JPEG and WebP are the textures read (Pillow reads their headers alone)
    import PIL.Image

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PIL.Image.DecompressionBombWarning)
        try:
            with PIL.Image.open(io.BytesIO(data)) as image:
                return int(image.size[0]), int(image.size[1])
        except PIL.Image.DecompressionBombError:
            return MAX_TEXTURE_PIXELS, 2  # past Pillow's own limit: past ours
        except Exception:  # a header Pillow cannot read: the decoder says so later
            return None
