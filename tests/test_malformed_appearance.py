"""Malformed appearance: a colour a file does not define is never made up, and WebP textures are read.

HOPE's printed can says ``usemtl textured:material_0`` while its MTL defines only
``textured:_texture``; trimesh then supplies a 2×2 grey placeholder image, which must not become
the model's colour (it made the can ``D_inf`` in the appearance convention, unflagged).
"""

from __future__ import annotations

import io
import json
import struct
import warnings

import pytest
from PIL import Image

import pimech
from pimech.errors import PimechWarning
from pimech.io import load
from tests.support import coloured

#: The coloured cube (one face red): C4 as a camera sees it, O as a shape.
SEEN, SHAPE = "C4", "O"


def _misnamed(tmp_path, materials: str) -> object:
    """The cube as an OBJ whose faces use a material its MTL does not define (``materials``: the MTL)."""
    path = coloured.cube_one_face().obj_files(tmp_path)
    path.write_text(path.read_text().replace("usemtl paint", "usemtl textured:material_0"))
    (tmp_path / "model.mtl").write_text(materials)
    return path


def test_a_usemtl_that_names_no_material_takes_the_only_one_with_a_warning(tmp_path):
    path = _misnamed(tmp_path, "newmtl textured:_texture\nKd 1 1 1\nmap_Kd texture.png\n")
    with pytest.warns(PimechWarning, match="'textured:material_0', which its MTL files do not define; their one "
                                           "material 'textured:_texture' is used"):
        report = pimech.analyze(path)
    assert report.symmetry.convention == "appearance" and report.symmetry.name == SEEN


def test_a_usemtl_that_names_no_material_among_several_is_judged_by_its_shape(tmp_path):
    path = _misnamed(tmp_path, "newmtl textured:_texture\nKd 1 1 1\nmap_Kd texture.png\nnewmtl red\nKd 1 0 0\n")
    geometry = load(path)
    assert geometry.appearance is None and "'textured:material_0'" in geometry.appearance_problem
    with pytest.warns(PimechWarning, match="judged by its shape alone"):
        report = pimech.analyze(path)
    assert report.symmetry.convention == "geometry" and report.symmetry.name == SHAPE
    with pytest.raises(pimech.GeometryError, match="needed by convention appearance"):
        pimech.analyze(path, convention="appearance")


def _png(colour: tuple[int, int, int], size: int = 2) -> bytes:
    out = io.BytesIO()
    Image.new("RGB", (size, size), colour).save(out, format="PNG")
    return out.getvalue()


@pytest.mark.parametrize("size", [2, 64])
def test_a_texture_of_one_colour_carries_no_appearance(tmp_path, size):
    # trimesh's placeholder (2×2, one grey), or any texture that shows one colour where the faces take it.
    path = coloured.cube_one_face().obj_files(tmp_path)
    (tmp_path / "texture.png").write_bytes(_png((100, 100, 100), size))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is missing: a uniform colour is no colour, without a word
        geometry = load(path)
        report = pimech.analyze(path)
    assert geometry.appearance is None and geometry.appearance_problem is None
    assert report.symmetry.convention == "geometry" and report.symmetry.name == SHAPE


def _webp(png: bytes) -> bytes:
    out = io.BytesIO()
    Image.open(io.BytesIO(png)).save(out, format="WEBP", lossless=True)
    return out.getvalue()


def test_an_obj_with_a_webp_texture_is_read(tmp_path):
    path = coloured.cube_one_face().obj_files(tmp_path)
    (tmp_path / "texture.webp").write_bytes(_webp((tmp_path / "texture.png").read_bytes()))
    (tmp_path / "texture.png").unlink()
    (tmp_path / "model.mtl").write_text("newmtl paint\nKd 1 1 1\nmap_Kd texture.webp\n")
    geometry = load(path)
    assert geometry.appearance is not None and geometry.appearance_problem is None
    assert pimech.analyze(path).symmetry.name == SEEN


def test_a_gltf_texture_through_ext_texture_webp_is_read(tmp_path):
    glb = coloured.cube_one_face().glb(textured=True)
    size = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20: 20 + size])
    blob = glb[20 + size + 8:]
    view = doc["bufferViews"][3]
    webp = _webp(blob[view["byteOffset"]: view["byteOffset"] + view["byteLength"]])
    # The WebP image appended to the buffer; the texture names it through the extension only.
    offset = len(blob) + (-len(blob)) % 4
    blob = blob + b"\0" * (offset - len(blob)) + webp + b"\0" * ((-len(webp)) % 4)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": offset, "byteLength": len(webp)})
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["images"] = [{"bufferView": 4, "mimeType": "image/webp"}]
    doc["textures"] = [{"extensions": {"EXT_texture_webp": {"source": 0}}}]
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["EXT_texture_webp"]
    text = json.dumps(doc).encode()
    text += b" " * ((-len(text)) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    path = tmp_path / "model.glb"
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    geometry = load(path)
    assert geometry.appearance is not None and geometry.appearance_problem is None
    assert pimech.analyze(path).symmetry.name == SEEN
