"""glTF 2.0 readers (binary ``.glb`` and JSON ``.gltf`` with embedded buffers).

pimech reads glTF itself rather than through trimesh: a scene is flattened in
one pass over its node trees (trimesh's flattening is super-linear in the
depth: 150 nested nodes took 7 s), a node graph that is not a forest (a
cycle, a node with two parents) is a clear error, and the instanced size is
checked against the geometry limits *before* any vertex is transformed, so
a small file that instances one mesh a million times is refused at once.

Positions and triangles (or points) are read, and the colour of each
triangle primitive (:mod:`pimech.appearance`): its ``COLOR_0`` (linear, as
glTF stores it) times its material's ``baseColorFactor``, times the
``baseColorTexture`` at ``TEXCOORD_0`` where it has one (an image in a
buffer view, a data URI, or a file beside the model through
:class:`.assets.Assets`). Animations, normals and the other PBR maps are
skipped.
"""

from __future__ import annotations

import base64
import json
import struct
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import NDArray

from ..appearance import Appearance, Texture, UnreadableTexture, concatenate, decode_texture, from_uv, is_uniform, white
from ..errors import GeometryError, PimechError
from ..geometry import MAX_FACES, MAX_VERTICES
from ._format import RawModel
from .admission import AMPLIFICATION, BYTES_PER_ELEMENT, FREE_ELEMENTS
from .assets import Assets

_GLB_MAGIC = 0x46546C67
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_COMPONENTS = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_UNSUPPORTED = ("KHR_draco_mesh_compression", "EXT_meshopt_compression")
#: More nodes than this in one file is refused (a scene of parts has hundreds).
MAX_NODES = 100_000


def read_glb(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
    if len(data) < 20:
        raise GeometryError(where, "not a GLB file (too short)")
    magic, version, _length = struct.unpack_from("<III", data, 0)
    if magic != _GLB_MAGIC:
        raise GeometryError(where, "not a GLB file (no glTF magic)")
    if version != 2:
        raise GeometryError(where, f"glTF version {version} is not supported (only 2)")
    doc: Any = None
    binary = b""
    offset = 12
    while offset + 8 <= len(data):
        size, kind = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8: offset + 8 + size]
        if len(chunk) < size:
            raise GeometryError(where, "GLB chunk is truncated")
        if kind == _CHUNK_JSON and doc is None:
            doc = _parse_json(chunk, where)
        elif kind == _CHUNK_BIN and not binary:
            binary = chunk
        offset += 8 + size
    if doc is None:
        raise GeometryError(where, "GLB file has no JSON chunk")
    return _flattened(_Scene(doc, where, glb_binary=binary, assets=assets, size=len(data)))


def read_gltf(data: bytes, where: str, assets: Assets | None = None) -> RawModel:
    return _flattened(_Scene(_parse_json(data, where), where, glb_binary=None, assets=assets, size=len(data)))


def _flattened(scene: _Scene) -> RawModel:
    """The scene flattened; a JSON value of a type the glTF schema does not allow where the reader did
    not check it (every value of the document is the file's) is a clear error, not an internal one."""
    try:
        return scene.flatten()
    except PimechError:  # the reader's own errors (a ValueError too) say what they found
        raise
    except (TypeError, ValueError, AttributeError, KeyError, IndexError) as exc:
        raise GeometryError(scene.where, f"glTF JSON does not follow the glTF schema ({type(exc).__name__}: "
                                         f"{str(exc)[:80]})") from None


def _parse_json(data: bytes, where: str) -> Any:
    try:
        doc = json.loads(data.decode("utf-8"))
    except RecursionError:
        raise GeometryError(where, "glTF JSON is nested too deeply") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise GeometryError(where, f"glTF JSON does not parse ({str(exc)[:80]})") from None
    if not isinstance(doc, dict):
        raise GeometryError(where, "glTF JSON is not an object")
    return doc


def _node_matrix(node: dict[str, Any]) -> NDArray[np.float64]:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    x, y, z, w = np.asarray(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64)
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m[:3, :3] = rot * np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64)
    m[:3, 3] = np.asarray(node.get("translation", [0, 0, 0]), dtype=np.float64)
    return m


_Mesh = tuple[list[NDArray[np.float64]], list[NDArray[np.int64]], list[NDArray[np.float64]],
              list[Appearance | None]]


class _Scene:
    def __init__(self, doc: dict[str, Any], where: str, glb_binary: bytes | None, assets: Assets | None = None,
                 size: int = 0) -> None:
        self.doc, self.where, self.glb = doc, where, glb_binary
        self.assets = assets or Assets()
        self._textures: dict[int, Texture | None] = {}
        required = set(doc.get("extensionsRequired") or [])
        bad = sorted(required.intersection(_UNSUPPORTED))
        if bad:
            raise GeometryError(where, f"compressed glTF ({', '.join(bad)}) is not supported")
        self._buffers: dict[int, bytes] = {}
        self._meshes: dict[int, _Mesh] = {}
        self._accessors: dict[tuple[Any, tuple[str, ...]], NDArray[np.float64]] = {}
        # What the file may materialise (admission.AMPLIFICATION), and what it has so far.
        self._budget = max(FREE_ELEMENTS, AMPLIFICATION * size // BYTES_PER_ELEMENT)
        self._materialised = 0

    def _fail(self, what: str) -> GeometryError:
        return GeometryError(self.where, what)

    def _list(self, key: str) -> list[Any]:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            raise self._fail(f"glTF '{key}' is not a list")
        return value

    def _item(self, key: str, index: Any) -> dict[str, Any]:
        items = self._list(key)
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
            raise self._fail(f"glTF {key} index {index!r} is out of range")
        item = items[index]
        if not isinstance(item, dict):
            raise self._fail(f"glTF {key}[{index}] is not an object")
        return item

    def _buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            buf = self._item("buffers", index)
            uri = buf.get("uri")
            if uri is None:
                if self.glb is None:
                    raise self._fail(f"buffer {index} has no data")
                data = self.glb
            elif isinstance(uri, str) and uri.startswith("data:") and ";base64," in uri:
                try:
                    data = base64.b64decode(uri.split(";base64,", 1)[1], validate=True)
                except ValueError:
                    raise self._fail(f"buffer {index} has invalid base64 data") from None
            else:
                raise self._fail(f"buffer {index} refers to an external file ({str(uri)[:60]!r}); "
                                 "upload a .glb or a .gltf with embedded buffers")
            self._buffers[index] = data
        return self._buffers[index]

    def _materialise(self, count: int, what: str) -> None:
        """Count ``count`` more elements against what the file may materialise, before they are."""
        self._materialised += count
        if self._materialised > self._budget:
            raise self._fail(f"{what} would make the file materialise more than {self._budget} elements ("
                             f"{AMPLIFICATION} per {BYTES_PER_ELEMENT} bytes it holds, or {FREE_ELEMENTS})")

    def _accessor(self, index: Any, kinds: tuple[str, ...]) -> NDArray[np.float64]:
        """An accessor's elements as ``(count, width)`` float64, read once, and admitted before anything is
        allocated: its count against what the file may materialise (:meth:`_materialise`), and against
        its buffer view's bytes where it has one (zeros, glTF's default, where it has none); a sparse
        accessor's substitutions against theirs."""
        key = (index, kinds)
        if key not in self._accessors:
            self._accessors[key] = self._read_accessor(index, kinds)
        return self._accessors[key]

    def _read_accessor(self, index: Any, kinds: tuple[str, ...]) -> NDArray[np.float64]:
        acc = self._item("accessors", index)
        kind = acc.get("type")
        if kind not in kinds:
            raise self._fail(f"accessor {index} has type {kind!r}, expected {' or '.join(kinds)}")
        dtype = _COMPONENTS.get(acc.get("componentType"))  # type: ignore[arg-type]
        count = acc.get("count")
        if dtype is None or not _is_count(count):
            raise self._fail(f"accessor {index} has an invalid componentType or count")
        width = _WIDTH[kind]
        what = f"accessor {index}"
        self._materialise(count, what)
        if "bufferView" in acc:
            values = self._elements(acc["bufferView"], acc.get("byteOffset", 0), count, dtype, width, what)
        else:
            values = np.zeros((count, width))
        if "sparse" in acc:
            self._substitute(values, acc["sparse"], dtype, width, what)
        if acc.get("normalized") and np.dtype(dtype).kind in "iu":
            values /= float(np.iinfo(np.dtype(dtype)).max)
        return values

    def _elements(self, view_index: Any, offset: Any, count: int, dtype: str, width: int, what: str,
                  tight: bool = False) -> NDArray[np.float64]:
        """``count`` elements of ``width`` components from a buffer view, checked to lie inside it before
        they are read (``tight``: packed, as sparse indices and values are)."""
        view = self._item("bufferViews", view_index)
        data = self._buffer(view.get("buffer", 0))
        item = np.dtype(dtype).itemsize * width
        try:
            stride = item if tight else int(view.get("byteStride") or item)
            view_start = int(view.get("byteOffset", 0))
            view_end = view_start + int(view.get("byteLength", 0))
            start = view_start + int(offset)
        except (TypeError, ValueError):
            raise self._fail(f"{what} has invalid offsets") from None
        end = start + (count - 1) * stride + item if count else start
        if view_start < 0 or start < view_start or stride < item or end > view_end or view_end > len(data):
            raise self._fail(f"{what} reads past the end of its buffer")
        raw = np.frombuffer(data, dtype=np.uint8, count=end - start, offset=start) if count else np.zeros(0, np.uint8)
        if count and stride != item:
            rows = np.lib.stride_tricks.as_strided(raw, shape=(count, item), strides=(stride, 1))
            raw = np.ascontiguousarray(rows).reshape(-1)
        return raw.view(dtype).reshape(count, width).astype(np.float64)

    def _substitute(self, values: NDArray[np.float64], sparse: Any, dtype: str, width: int, what: str) -> None:
        """Apply a sparse accessor's substitutions to ``values`` (its base) in place."""
        block = sparse if isinstance(sparse, dict) else {}
        indices, replaced, count = block.get("indices"), block.get("values"), block.get("count")
        if not isinstance(indices, dict) or not isinstance(replaced, dict) or not _is_count(count) or count < 1:
            raise self._fail(f"{what} has an invalid sparse block")
        index_type = _COMPONENTS.get(indices.get("componentType"))  # type: ignore[arg-type]
        if index_type not in ("<u1", "<u2", "<u4") or count > values.shape[0]:
            raise self._fail(f"{what} has invalid sparse indices")
        at = self._elements(indices.get("bufferView"), indices.get("byteOffset", 0), count, index_type, 1,
                            f"{what} sparse indices", tight=True).reshape(-1).astype(np.int64)
        if at.size and (at.max() >= values.shape[0] or np.any(np.diff(at) <= 0)):
            raise self._fail(f"{what} has sparse indices out of range or not increasing")
        values[at] = self._elements(replaced.get("bufferView"), replaced.get("byteOffset", 0), count, dtype, width,
                                    f"{what} sparse values", tight=True)

    def _mesh(self, index: int) -> _Mesh:
        if index not in self._meshes:
            mesh = self._item("meshes", index)
            tri_v: list[NDArray[np.float64]] = []
            tri_f: list[NDArray[np.int64]] = []
            points: list[NDArray[np.float64]] = []
            tri_a: list[Appearance | None] = []
            primitives = mesh.get("primitives") or []
            if not isinstance(primitives, list):
                raise self._fail(f"glTF mesh {index} primitives is not a list")
            for prim in primitives:
                attributes = prim.get("attributes") if isinstance(prim, dict) else None
                if not isinstance(attributes, dict) or "POSITION" not in attributes:
                    continue
                pos = self._accessor(attributes["POSITION"], ("VEC3",))
                mode = prim.get("mode", 4)
                if "indices" in prim:
                    idx = self._accessor(prim["indices"], ("SCALAR",)).reshape(-1).astype(np.int64)
                else:
                    idx = np.arange(pos.shape[0], dtype=np.int64)
                if idx.size and (idx.min() < 0 or idx.max() >= pos.shape[0]):
                    raise self._fail(f"mesh {index} has a vertex index out of range")
                # What this primitive builds (its triangles, their colours), each primitive afresh.
                self._materialise(pos.shape[0] + idx.size, f"mesh {index}")
                if mode == 0:
                    points.append(pos[idx])
                    continue
                faces = _triangles(idx, mode)
                if faces is None:
                    continue  # lines
                tri_v.append(pos)
                tri_f.append(faces)
                tri_a.append(self._appearance(prim, pos.shape[0], faces))
            self._meshes[index] = (tri_v, tri_f, points, tri_a)
        return self._meshes[index]

    # ------------------------------------------------------------- colour
    def _appearance(self, prim: dict[str, Any], count: int, faces: NDArray[np.int64]) -> Appearance | None:
        """A triangle primitive's colour: ``COLOR_0 × baseColorFactor × baseColorTexture``, or ``None``
        where it has neither vertex colours nor a material."""
        attributes = prim["attributes"]
        material = self._item("materials", prim["material"]) if "material" in prim else None
        pbr = (material or {}).get("pbrMetallicRoughness") or {}
        factor = pbr.get("baseColorFactor", [1, 1, 1, 1])
        if not isinstance(factor, list) or len(factor) < 3 or not all(_is_number(x) for x in factor):
            raise self._fail(f"glTF material {prim['material']} has an invalid baseColorFactor")
        factor = np.asarray(factor[:3], dtype=np.float64)
        colour = np.ones((count, 3)) * factor
        if "COLOR_0" in attributes:
            colour = colour * self._per_vertex(attributes["COLOR_0"], ("VEC3", "VEC4"), count)[:, :3]
        if material is None and "COLOR_0" not in attributes:
            return None
        colour = np.clip(colour, 0.0, 1.0)
        texture_ref = pbr.get("baseColorTexture")
        if not isinstance(texture_ref, dict) or "index" not in texture_ref:
            kind = "vertex_colors" if "COLOR_0" in attributes else "face_colors"
            return Appearance(kind, np.ascontiguousarray(colour.astype(np.float32)[faces]))
        texture = self._texture(texture_ref["index"])
        uv_name = f"TEXCOORD_{texture_ref.get('texCoord', 0)}"
        if texture is None or uv_name not in attributes:
            return None
        # glTF puts v = 0 at the image's top; pimech's textures, as OBJ and PLY, at its bottom.
        uv = self._per_vertex(attributes[uv_name], ("VEC2",), count) * np.array([1.0, -1.0]) + np.array([0.0, 1.0])
        return from_uv(uv, faces, texture, colour)

    def _per_vertex(self, index: Any, kinds: tuple[str, ...], count: int) -> NDArray[np.float64]:
        """An attribute accessor of a primitive of ``count`` vertices: one element a vertex."""
        values = self._accessor(index, kinds)
        if values.shape[0] != count:
            raise self._fail(f"accessor {index} has {values.shape[0]} elements for a primitive of {count} vertices")
        return values

    def _texture(self, index: Any) -> Texture | None:
        """The image a texture shows (``None``, and a problem recorded, if it cannot be had)."""
        if not isinstance(index, int) or index in self._textures:
            return self._textures.get(index) if isinstance(index, int) else None
        texture_item = self._item("textures", index)
        webp = (texture_item.get("extensions") or {}).get("EXT_texture_webp")
        source = webp.get("source") if isinstance(webp, dict) and "source" in webp else texture_item.get("source")
        image = self._item("images", source)
        name = f"images[{source}]"
        if "bufferView" in image:
            view = self._item("bufferViews", image["bufferView"])
            data = self._buffer(view.get("buffer", 0))
            start = int(view.get("byteOffset", 0))
            raw: bytes | None = data[start: start + int(view.get("byteLength", 0))]
        elif isinstance(image.get("uri"), str) and image["uri"].startswith("data:") and ";base64," in image["uri"]:
            try:
                raw = base64.b64decode(image["uri"].split(";base64,", 1)[1], validate=True)
            except ValueError:
                raise self._fail(f"{name} has invalid base64 data") from None
        else:
            name = str(image.get("uri"))
            raw = self.assets.get(name)
        texture = None
        if raw is not None and self.assets.bounded(name, raw):
            try:
                texture = decode_texture(raw, name, self.where)
            except UnreadableTexture as exc:
                self.assets.problems.append(exc.what)
        self.assets.check(self.where)
        self._textures[index] = texture
        return texture

    def _roots(self) -> list[int]:
        nodes = self._list("nodes")
        scenes = self._list("scenes")
        if scenes:
            chosen = self.doc.get("scene", 0)
            scene = self._item("scenes", chosen)
            roots = scene.get("nodes", [])
        else:
            children = {c for n in nodes if isinstance(n, dict) for c in (n.get("children") or [])}
            roots = [i for i in range(len(nodes)) if i not in children]
        if not isinstance(roots, list):
            raise self._fail("glTF scene nodes is not a list")
        return roots

    def flatten(self) -> RawModel:
        nodes = self._list("nodes")
        if len(nodes) > MAX_NODES:
            raise self._fail(f"glTF has {len(nodes)} nodes, more than {MAX_NODES}")
        # Plan first: which mesh is instanced with which world matrix. Each node
        # is visited at most once, so a cycle or a shared child is found here.
        seen: set[int] = set()
        instances: list[tuple[int, NDArray[np.float64]]] = []
        stack = [(r, np.eye(4)) for r in reversed(self._roots())]
        while stack:
            index, parent = stack.pop()
            node = self._item("nodes", index)
            if index in seen:
                raise self._fail(f"glTF node {index} is reached twice (a cycle or a shared child)")
            seen.add(index)
            try:
                world = parent @ _node_matrix(node)
            except (TypeError, ValueError):
                raise self._fail(f"glTF node {index} has an invalid transform") from None
            if "mesh" in node:
                self._item("meshes", node["mesh"])  # an index in range, before it is planned
                instances.append((node["mesh"], world))
            children = node.get("children") or []
            if not isinstance(children, list):
                raise self._fail(f"glTF node {index} children is not a list")
            stack.extend((c, world) for c in reversed(children))
        self._admit(instances)
        out_v: list[NDArray[np.float64]] = []
        out_f: list[NDArray[np.int64]] = []
        out_p: list[NDArray[np.float64]] = []
        out_a: list[Appearance | None] = []
        base = 0
        for mesh, world in instances:
            tri_v, tri_f, pts, tri_a = self._mesh(mesh)
            for v, f, a in zip(tri_v, tri_f, tri_a, strict=True):
                out_v.append(v @ world[:3, :3].T + world[:3, 3])
                out_f.append(f + base)
                out_a.append(a)
                base += v.shape[0]
            out_p.extend(p @ world[:3, :3].T + world[:3, 3] for p in pts)
        if out_f and sum(f.shape[0] for f in out_f):
            return RawModel(np.concatenate(out_v), np.concatenate(out_f), *self._colour(out_a, out_f))
        if out_p:
            return RawModel(np.concatenate(out_p), None)
        raise self._fail("glTF file contains no geometry")

    def _admit(self, instances: list[tuple[int, NDArray[np.float64]]]) -> None:
        """Refuse a scene whose instances would materialise more than the limits, or more than the file
        may (:data:`.admission.AMPLIFICATION`), before any is transformed."""
        sizes: dict[int, tuple[int, int]] = {}
        for mesh in dict.fromkeys(m for m, _ in instances):
            tri_v, tri_f, pts, _ = self._mesh(mesh)
            sizes[mesh] = (sum(v.shape[0] for v in tri_v) + sum(p.shape[0] for p in pts),
                           sum(f.shape[0] for f in tri_f))
        total_v = sum(sizes[m][0] for m, _ in instances)
        total_f = sum(sizes[m][1] for m, _ in instances)
        if total_v > MAX_VERTICES or total_f > MAX_FACES:
            raise self._fail(f"the scene instances {total_v} vertices and {total_f} faces, more than "
                             f"the limits of {MAX_VERTICES} and {MAX_FACES}")
        if total_v + total_f > self._budget:
            raise self._fail(f"the scene instances {total_v + total_f} vertices and faces, more than the file may "
                             f"materialise ({self._budget}: {AMPLIFICATION} per {BYTES_PER_ELEMENT} bytes it "
                             f"holds, or {FREE_ELEMENTS})")

    def _colour(self, parts: list[Appearance | None], faces: list[NDArray[np.int64]]
                ) -> tuple[Appearance | None, str | None]:
        """The scene's appearance (primitives without colour are white, glTF's default), and its problem."""
        problem = "; ".join(self.assets.problems) or None
        if all(a is None for a in parts) or problem is not None:
            return None, problem
        joined = concatenate([a if a is not None else white(f.shape[0]) for a, f in zip(parts, faces, strict=True)])
        return (None if is_uniform(joined) else joined), None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_count(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _triangles(idx: NDArray[np.int64], mode: Any) -> NDArray[np.int64] | None:
    if mode == 4:
        n = idx.size // 3
        return idx[: 3 * n].reshape(n, 3)
    if mode in (5, 6) and idx.size >= 3:
        k = np.arange(idx.size - 2)
        if mode == 5:  # strip: every other triangle reversed to keep the winding
            even = (k % 2) == 0
            a, b, c = idx[k], np.where(even, idx[k + 1], idx[k + 2]), np.where(even, idx[k + 2], idx[k + 1])
        else:  # fan
            a, b, c = np.full(k.size, idx[0]), idx[k + 1], idx[k + 2]
        return np.stack([a, b, c], axis=1)
    if mode in (5, 6):
        return np.zeros((0, 3), dtype=np.int64)
    return None


#: This family's readers, by format (:data:`pimech.formats.MODEL_FORMATS`).
READERS = {"glb": read_glb, "gltf": read_gltf}
