"""Coloured analytic shapes with known groups, and the files that carry their colour.

Each shape is a triangle soup (every face its own three corners) with one
colour per face, so the same colouring can be written as face colours, as
vertex colours, or as a UV texture whose every face reads a solid patch.
"""

from __future__ import annotations

import base64
import io
import json
import struct
import zlib
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

GREY = (128, 128, 128)
RED = (200, 30, 30)
#: Where each colour's faces read the texture (:func:`patch_texture`): red only in its top-right
#: quadrant, so a texture read mirrored in u or in v reads grey everywhere.
PATCH_UV = {GREY: (0.25, 0.25), RED: (0.75, 0.75)}


class Coloured:
    """A soup ``(vertices (3m, 3), faces (m, 3))`` and an 8-bit colour per face ``(m, 3)``."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray) -> None:
        self.vertices, self.faces, self.colours = vertices, faces, colours

    @classmethod
    def from_mesh(cls, m: trimesh.Trimesh, red: np.ndarray) -> Coloured:
        v = np.asarray(m.vertices)[np.asarray(m.faces)].reshape(-1, 3)
        f = np.arange(v.shape[0]).reshape(-1, 3)
        colours = np.where(red[:, None], np.array(RED), np.array(GREY)).astype(np.uint8)
        return cls(v, f, colours)

    def moved(self, rotation: np.ndarray, shift: np.ndarray) -> Coloured:
        return Coloured(self.vertices @ rotation.T + shift, self.faces, self.colours)

    def vertex_colours(self) -> np.ndarray:
        return np.repeat(self.colours, 3, axis=0)

    def with_noise(self, delta: float, seed: int = 0) -> Coloured:
        """Per-vertex colours with uniform noise of ``±delta`` per 8-bit channel (no pattern)."""
        rng = np.random.default_rng(seed)
        noisy = self.vertex_colours() + rng.uniform(-delta, delta, (self.vertices.shape[0], 3))
        out = Coloured(self.vertices, self.faces, self.colours)
        out.noisy = np.clip(np.round(noisy), 0, 255).astype(np.uint8)  # type: ignore[attr-defined]
        return out

    # ------------------------------------------------------------------ files
    def ply(self, colours: np.ndarray | None = None) -> bytes:
        """Binary PLY with per-vertex colours."""
        c = self.vertex_colours() if colours is None else colours
        head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(self.vertices)}\n"
                "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
                "property uchar green\nproperty uchar blue\n"
                f"element face {len(self.faces)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
        vert = np.zeros(len(self.vertices), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
        vert["p"], vert["c"] = self.vertices, c
        face = np.zeros(len(self.faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
        face["n"], face["i"] = 3, self.faces
        return head + vert.tobytes() + face.tobytes()

    def off(self) -> bytes:
        """OFF with one 8-bit colour after each face's indices."""
        rows = [f"OFF\n{len(self.vertices)} {len(self.faces)} 0"]
        rows += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in self.vertices]
        rows += [f"3 {a} {b} {c} {r} {g} {bl}" for (a, b, c), (r, g, bl) in zip(self.faces, self.colours, strict=True)]
        return ("\n".join(rows) + "\n").encode()

    def uv(self) -> np.ndarray:
        """Per-vertex texture coordinates: every corner of a face at its colour's patch."""
        per_face = np.array([PATCH_UV[tuple(int(x) for x in c)] for c in self.colours])
        return np.repeat(per_face, 3, axis=0)

    def obj_files(self, directory: Path, name: str = "model", texture: str = "texture.png") -> Path:
        """OBJ + MTL + texture (PNG, or JPEG for a ``.jpg`` name) in ``directory``; the path of the OBJ."""
        lines = [f"mtllib {name}.mtl", "usemtl paint"]
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in self.vertices]
        lines += [f"vt {u:.9g} {v:.9g}" for u, v in self.uv()]
        lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in self.faces]
        (directory / f"{name}.obj").write_text("\n".join(lines) + "\n")
        (directory / f"{name}.mtl").write_text(f"newmtl paint\nKd 1 1 1\nmap_Kd {texture}\n")
        (directory / texture).write_bytes(patch_texture(image_format="JPEG" if texture.endswith(".jpg") else "PNG"))
        return directory / f"{name}.obj"

    def obj_material_files(self, directory: Path) -> Path:
        """OBJ + MTL whose materials carry the colours (``Kd``, no texture); the path of the OBJ."""
        lines = ["mtllib materials.mtl"] + [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in self.vertices]
        names = {GREY: "grey", RED: "red"}
        for (a, b, c), colour in zip(self.faces, self.colours, strict=True):
            lines += [f"usemtl {names[tuple(int(x) for x in colour)]}", f"f {a + 1} {b + 1} {c + 1}"]
        (directory / "model.obj").write_text("\n".join(lines) + "\n")
        (directory / "materials.mtl").write_text("".join(
            f"newmtl {n}\nKd {c[0] / 255:.6f} {c[1] / 255:.6f} {c[2] / 255:.6f}\n" for c, n in names.items()))
        return directory / "model.obj"

    def bop_ply_files(self, directory: Path, name: str = "obj_000001", texture: str = "obj_000001.png") -> Path:
        """BOP's textured PLY (``comment TextureFile``, per-vertex ``texture_u/v``) and its PNG."""
        uv = self.uv()
        head = (f"ply\nformat ascii 1.0\ncomment TextureFile {texture}\nelement vertex {len(self.vertices)}\n"
                "property float x\nproperty float y\nproperty float z\nproperty float texture_u\n"
                f"property float texture_v\nelement face {len(self.faces)}\n"
                "property list uchar int vertex_indices\nend_header\n")
        rows = [f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g} {t[0]:.6g} {t[1]:.6g}"
                for p, t in zip(self.vertices, uv, strict=True)]
        rows += [f"3 {a} {b} {c}" for a, b, c in self.faces]
        (directory / f"{name}.ply").write_text(head + "\n".join(rows) + "\n")
        (directory / texture).write_bytes(patch_texture())
        return directory / f"{name}.ply"

    def gltf_files(self, directory: Path, texture: str = "texture.png") -> Path:
        """A ``.gltf`` (its buffer a data URI) whose texture is a file beside it; the path of the glTF."""
        glb = self.glb(textured=True)
        size = struct.unpack_from("<I", glb, 12)[0]
        doc = json.loads(glb[20: 20 + size])
        blob = glb[20 + size + 8:]
        image_view = doc["bufferViews"].pop()
        doc["buffers"] = [{"byteLength": image_view["byteOffset"],
                           "uri": "data:application/octet-stream;base64,"
                                  + base64.b64encode(blob[: image_view["byteOffset"]]).decode()}]
        doc["images"] = [{"uri": texture}]
        (directory / "model.gltf").write_text(json.dumps(doc))
        (directory / texture).write_bytes(patch_texture())
        return directory / "model.gltf"

    def glb(self, textured: bool = False) -> bytes:
        """GLB with ``COLOR_0`` vertex colours, or with an embedded texture and ``TEXCOORD_0``."""
        positions = self.vertices.astype("<f4")
        indices = self.faces.astype("<u4").ravel()
        attribute = (self.uv().astype("<f4") * np.array([1, -1], "<f4") + np.array([0, 1], "<f4")
                     if textured else (self.vertex_colours() / 255.0).astype("<f4"))
        image = patch_texture() if textured else b""
        chunks = [positions.tobytes(), indices.tobytes(), attribute.tobytes(), image]
        offsets = np.cumsum([0] + [len(c) + (-len(c)) % 4 for c in chunks])
        blob = b"".join(c + b"\0" * ((-len(c)) % 4) for c in chunks)
        views = [{"buffer": 0, "byteOffset": int(offsets[i]), "byteLength": len(chunks[i])} for i in range(4)]
        attributes = {"POSITION": 0, ("TEXCOORD_0" if textured else "COLOR_0"): 2}
        doc: dict = {
            "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": attributes, "indices": 1, "mode": 4}]}],
            "buffers": [{"byteLength": len(blob)}], "bufferViews": views[:3] + (views[3:] if textured else []),
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": len(positions), "type": "VEC3"},
                {"bufferView": 1, "componentType": 5125, "count": len(indices), "type": "SCALAR"},
                {"bufferView": 2, "componentType": 5126, "count": len(positions),
                 "type": "VEC2" if textured else "VEC3"}],
        }
        if textured:
            doc["meshes"][0]["primitives"][0]["material"] = 0
            doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
            doc["textures"] = [{"source": 0}]
            doc["images"] = [{"bufferView": 3, "mimeType": "image/png"}]
        text = trimesh.util.jsonify(doc).encode()
        text += b" " * ((-len(text)) % 4)
        body = (struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob)
        return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


class ColouredCloud:
    """Points sampled on a coloured shape ``(n, 3)``, each with its face's 8-bit colour ``(n, 3)``:
    what an RGB-D scan or a reconstruction of it gives."""

    def __init__(self, points: np.ndarray, colours: np.ndarray) -> None:
        self.points, self.colours = points, colours

    def ply(self, coloured: bool = True) -> bytes:
        """Binary PLY of the points, with ``red green blue`` where ``coloured``."""
        colour = "property uchar red\nproperty uchar green\nproperty uchar blue\n" if coloured else ""
        head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(self.points)}\n"
                f"property float x\nproperty float y\nproperty float z\n{colour}end_header\n").encode()
        row = np.zeros(len(self.points), dtype=[("p", "<f4", 3)] + ([("c", "u1", 3)] if coloured else []))
        row["p"] = self.points
        if coloured:
            row["c"] = self.colours
        return head + row.tobytes()

    def xyz(self, fractions: bool = False, normals: np.ndarray | None = None) -> bytes:
        """``x y z r g b`` lines (0-255, or fractions in [0, 1]); with ``normals``, MeshLab's
        ``x y z nx ny nz r g b``."""
        colour = self.colours / 255.0 if fractions else self.colours
        table = np.hstack([self.points] + ([normals] if normals is not None else []) + [colour])
        fmt = " ".join(["%.7g"] * (table.shape[1] - 3)) + (" %.6f" * 3 if fractions else " %d" * 3)
        buffer = io.StringIO()
        np.savetxt(buffer, table, fmt=fmt)
        return buffer.getvalue().encode()

    def pcd(self) -> bytes:
        """ASCII PCD with a packed ``rgb`` field (PCL's layout: a float whose bytes are 0RGB)."""
        packed = (self.colours[:, 0].astype(np.uint32) << 16 | self.colours[:, 1].astype(np.uint32) << 8
                  | self.colours[:, 2].astype(np.uint32)).view(np.float32)
        head = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
                f"WIDTH {len(self.points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(self.points)}\n"
                "DATA binary\n").encode()
        row = np.zeros(len(self.points), dtype=[("p", "<f4", 3), ("c", "<f4")])
        row["p"], row["c"] = self.points, packed
        return head + row.tobytes()


def sampled(shape: Coloured, count: int = 20_000, seed: int = 1) -> ColouredCloud:
    """``count`` points drawn uniformly over the shape's surface, each with its face's colour."""
    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    points, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return ColouredCloud(np.asarray(points), shape.colours[face])


def png_header_only(width: int, height: int) -> bytes:
    """A PNG that declares ``width × height`` pixels in a few hundred bytes (a decompression bomb)."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
            + chunk(b"IEND", b""))


def patch_texture(size: int = 64, image_format: str = "PNG") -> bytes:
    """A PNG (or JPEG): grey, with its top-right quadrant (u > ½, v > ½; row 0 is v = 1) red."""
    pixels = np.zeros((size, size, 3), dtype=np.uint8)
    pixels[:] = GREY
    pixels[: size // 2, size // 2:] = RED
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format=image_format, **({"quality": 95} if image_format == "JPEG" else {}))
    return out.getvalue()


def _normals(m: trimesh.Trimesh) -> np.ndarray:
    return np.asarray(m.face_normals)


def box_one_face(a: float = 1.0, b: float = 2.0, c: float = 3.0) -> Coloured:
    """A box with its +x face red: C2 about x (D2 as a shape)."""
    m = trimesh.creation.box((a, b, c))
    return Coloured.from_mesh(m, _normals(m)[:, 0] > 0.9)


def cube_one_face(a: float = 1.0) -> Coloured:
    """A cube with its +z face red: C4 about z (O as a shape)."""
    m = trimesh.creation.box((a, a, a))
    return Coloured.from_mesh(m, _normals(m)[:, 2] > 0.9)


def cylinder_one_cap(r: float = 0.5, h: float = 2.0, sections: int = 96) -> Coloured:
    """A cylinder with its +z cap red: C_inf, without the flip (D_inf as a shape)."""
    m = trimesh.creation.cylinder(radius=r, height=h, sections=sections)
    return Coloured.from_mesh(m, _normals(m)[:, 2] > 0.9)


def cylinder_stripe(r: float = 0.5, h: float = 2.0, sections: int = 96, half_width_deg: float = 20.0) -> Coloured:
    """A cylinder with a red stripe along its side, centred on +x: C2 about x."""
    m = trimesh.creation.cylinder(radius=r, height=h, sections=sections)
    centres = np.asarray(m.triangles_center)
    side = np.abs(_normals(m)[:, 2]) < 0.1
    angle = np.degrees(np.abs(np.arctan2(centres[:, 1], centres[:, 0])))
    return Coloured.from_mesh(m, side & (angle < half_width_deg))
