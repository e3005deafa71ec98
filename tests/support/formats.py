"""Write test geometry in every supported format (no downloads, no PIL)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh

MESH_FORMATS = ["ply", "ply_ascii", "obj", "stl", "stl_ascii", "off", "glb"]
CLOUD_FORMATS = ["ply", "pcd", "pcd_ascii", "xyz", "npy"]


def write_mesh(v, f, path_stem: Path, fmt: str) -> Path:
    m = trimesh.Trimesh(v, f, process=False)
    ext = fmt.split("_")[0]
    path = path_stem.with_suffix("." + ext)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "ply_ascii":
        path.write_bytes(m.export(file_type="ply", encoding="ascii"))
    elif fmt == "stl_ascii":
        path.write_text(m.export(file_type="stl_ascii"))
    else:
        data = m.export(file_type=ext)
        path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def write_cloud(points, path_stem: Path, fmt: str) -> Path:
    ext = fmt.split("_")[0]
    path = path_stem.with_suffix("." + ext)
    if ext == "ply":
        path.write_bytes(trimesh.PointCloud(points).export(file_type="ply"))
    elif ext == "pcd":
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        o3d.io.write_point_cloud(str(path), pc, write_ascii=(fmt == "pcd_ascii"))
    elif ext == "xyz":
        np.savetxt(path, points, fmt="%.17g")
    else:
        np.save(path, points)
    return path


def textured_obj(v, f, path: Path) -> Path:
    """An OBJ with texture coordinates and a material whose files are missing."""
    lines = ["mtllib missing_material.mtl", "usemtl wood"]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in v]
    lines += [f"vt {0.1 * (i % 10):.3f} {0.05 * (i % 20):.3f}" for i in range(len(v))]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    return path


def textured_glb(v, f, path: Path, translation=(0.0, 0.0, 0.0)) -> Path:
    """A GLB whose material's texture image is an external file that does not exist."""
    pos = np.asarray(v, dtype="<f4").tobytes()
    uv = np.zeros((len(v), 2), dtype="<f4").tobytes()
    idx = np.asarray(f, dtype="<u4").tobytes()
    binary = pos + uv + idx
    gltf = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": list(translation)}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                    "indices": 2, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"uri": "missing_texture.png"}],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
            {"buffer": 0, "byteOffset": len(pos), "byteLength": len(uv)},
            {"buffer": 0, "byteOffset": len(pos) + len(uv), "byteLength": len(idx)},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
             "min": np.min(v, axis=0).tolist(), "max": np.max(v, axis=0).tolist()},
            {"bufferView": 1, "componentType": 5126, "count": len(v), "type": "VEC2"},
            {"bufferView": 2, "componentType": 5125, "count": int(np.size(f)), "type": "SCALAR"},
        ],
    }
    js = json.dumps(gltf).encode()
    js += b" " * (-len(js) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(binary), 0x004E4942) + binary
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    return path


def huge_npy_header() -> bytes:
    """An NPY file whose header declares 10¹² × 3 doubles over 96 bytes of data."""
    head = b"{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000, 3), }"
    head += b" " * (-(len(head) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(head).to_bytes(2, "little") + head + b"\0" * 96


def glb(nodes, scene_nodes=(0,)):
    """A GLB of one tetrahedron mesh instanced by ``nodes``."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4").tobytes()
    idx = np.array([0, 1, 2, 0, 1, 3, 0, 2, 3, 1, 2, 3], "<u4").tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": list(scene_nodes)}], "nodes": nodes,
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"byteLength": len(pos + idx)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                           {"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx)}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5125, "count": 12, "type": "SCALAR"}]}
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(pos + idx), 0x004E4942) + pos + idx
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body
