"""Small files whose headers declare far more than they hold: name -> (format, bytes).

Each is under 64 KiB (most under 1 KiB) and declares at least 10⁷ elements, or a scene that instances
what it stores 2,000 times; each must be refused by admission before anything of the declared size is
allocated.
"""

from __future__ import annotations

import json
import struct

import numpy as np

_TETRA = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4")


def glb_of(doc: dict, binary: bytes = b"") -> bytes:
    """A GLB file of a glTF document and its binary chunk."""
    js = json.dumps({"asset": {"version": "2.0"}, **doc}).encode()
    js += b" " * (-len(js) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if binary:
        body += struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def _points_glb(accessor: dict, binary: bytes = b"", **doc: object) -> bytes:
    return glb_of({"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                   "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}]}],
                   "accessors": [accessor], **doc}, binary)


def _instanced_glb(copies: int, points: int = 1000) -> bytes:
    """A cloud of ``points`` points instanced ``copies`` times (children of one node)."""
    cloud = np.random.default_rng(0).normal(size=(points, 3)).astype("<f4").tobytes()
    nodes = [{"children": list(range(1, copies + 1))}] + [{"mesh": 0}] * copies
    return _points_glb({"bufferView": 0, "componentType": 5126, "count": points, "type": "VEC3"}, cloud,
                       nodes=nodes, bufferViews=[{"buffer": 0, "byteLength": len(cloud)}],
                       buffers=[{"byteLength": len(cloud)}])


def _ply(fmt: str, vertices: int, body: bytes, list_type: str = "uchar") -> bytes:
    return (f"ply\nformat {fmt} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face 1\nproperty list {list_type} int vertex_indices\nend_header\n"
            ).encode() + body


def _npy(shape: tuple[int, ...]) -> bytes:
    head = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}".encode()
    head += b" " * (-(len(head) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(head)) + head + b"\0" * 96


BOMBS: dict[str, tuple[str, bytes]] = {
    "bufferless.glb": ("glb", _points_glb({"componentType": 5126, "count": 200_000_000, "type": "VEC3"})),
    "bufferless_1e12.glb": ("glb", _points_glb({"componentType": 5126, "count": 10**12, "type": "VEC3"})),
    "sparse_base.glb": ("glb", _points_glb(
        {"componentType": 5126, "count": 10**9, "type": "VEC3",
         "sparse": {"count": 1, "indices": {"bufferView": 0, "componentType": 5125}, "values": {"bufferView": 1}}},
        b"\0" * 16, bufferViews=[{"buffer": 0, "byteLength": 4}, {"buffer": 0, "byteOffset": 4, "byteLength": 12}],
        buffers=[{"byteLength": 16}])),
    "sparse_count.glb": ("glb", _points_glb(
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
         "sparse": {"count": 10**9, "indices": {"bufferView": 0, "componentType": 5125}, "values": {"bufferView": 0}}},
        _TETRA.tobytes(), bufferViews=[{"buffer": 0, "byteLength": 48}], buffers=[{"byteLength": 48}])),
    "instances.glb": ("glb", _instanced_glb(2_000)),
    "vertices.ply": ("ply", _ply("binary_little_endian", 10**9, b"\0" * 100)),
    "vertices_ascii.ply": ("ply", _ply("ascii", 10**9, b"0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n")),
    "within_limit.ply": ("ply", _ply("binary_little_endian", 40_000_000, b"\0" * 100)),
    "list.ply": ("ply", _ply("binary_little_endian", 4, _TETRA.tobytes() + struct.pack("<I", 4_000_000_000)
                             + b"\0" * 12, list_type="uint")),
    "counts.off": ("off", b"OFF\n1000000000 1000000000 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n"),
    "triangles.stl": ("stl", b"\0" * 80 + struct.pack("<I", 4_000_000_000) + b"\0" * 100),
    "points.pcd": ("pcd", b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                          b"WIDTH 1000000000\nHEIGHT 1000\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1000000000000\n"
                          b"DATA binary\n" + b"\0" * 120),
    "compressed.pcd": ("pcd", b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                              b"WIDTH 40000000\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 40000000\n"
                              b"DATA binary_compressed\n" + struct.pack("<II", 16, 480_000_000) + b"\0" * 16),
    "shape.npy": ("npy", _npy((100_000_000_000, 3))),
}
