"""Admission before allocation: headers that declare more than their file holds are refused before
anything of that size is allocated, and what a reader then allocates is in proportion to its bytes."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pimech
from pimech.errors import GeometryError, TooLarge
from pimech.io import load_bytes
from pimech.io.admission import AMPLIFICATION, FREE_ELEMENTS
from pimech.poseio import Limits
from pimech.poseio.arrow import read_file
from tests.support import shapes
from tests.support.bombs import BOMBS, glb_of
from tests.support.formats import CLOUD_FORMATS, write_cloud, write_mesh

#: A refusal by admission allocates nothing of the declared size: the largest declares 10¹² × 3
#: doubles (24 TB); what is left is the parse of a header of a few hundred bytes and the reader's
#: modules (loaded before the test, by the first case).
REFUSAL_MEMORY = "16 MB"


@pytest.fixture(scope="module", autouse=True)
def _readers_loaded(tmp_path_factory):
    """Every reader's modules loaded (trimesh, Open3D) before memory is counted."""
    v, f = shapes.box()
    for fmt in ("ply", "stl", "off", "glb", "obj"):
        pimech.load(write_mesh(v, f, tmp_path_factory.mktemp(fmt) / "box", fmt))
    pimech.load(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 1\nPOINTS 4\n"
                b"DATA ascii\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n", format="pcd")


@pytest.mark.limit_memory(REFUSAL_MEMORY)
@pytest.mark.parametrize("name", sorted(BOMBS))
def test_a_header_that_declares_more_than_its_file_holds_is_refused_first(name):
    fmt, data = BOMBS[name]
    assert len(data) < 64 * 1024
    with pytest.raises(GeometryError) as err:
        load_bytes(data, fmt, name)
    assert str(err.value).startswith(f"{name}: ")


@pytest.mark.parametrize("fmt", ["ply", "stl", "off"])
def test_a_truncated_file_names_what_it_declares(tmp_path, fmt):
    v, f = shapes.box()
    data = write_mesh(v, f, tmp_path / "box", fmt).read_bytes()
    with pytest.raises(GeometryError, match="declares"):
        load_bytes(data[: len(data) * 2 // 3], fmt, "cut")


def _sparse_glb(base: bool) -> tuple[bytes, np.ndarray]:
    """A cloud of 6 points whose points 1 and 4 are replaced by a sparse accessor (over a base in the
    buffer, or over zeros without one); the expected points."""
    rng = np.random.default_rng(3)
    points = rng.normal(size=(6, 3)).astype("<f4")
    at = np.array([1, 4], "<u2")
    values = rng.normal(size=(2, 3)).astype("<f4")
    binary = points.tobytes() + values.tobytes() + at.tobytes()
    accessor = {"componentType": 5126, "count": 6, "type": "VEC3",
                "sparse": {"count": 2, "indices": {"bufferView": 2, "componentType": 5123},
                           "values": {"bufferView": 1}}}
    if base:
        accessor["bufferView"] = 0
    expected = points.astype(np.float64) if base else np.zeros((6, 3))
    expected[at] = values
    doc = {"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}]}], "accessors": [accessor],
           "bufferViews": [{"buffer": 0, "byteLength": 72}, {"buffer": 0, "byteOffset": 72, "byteLength": 24},
                           {"buffer": 0, "byteOffset": 96, "byteLength": 4}],
           "buffers": [{"byteLength": len(binary)}]}
    return glb_of(doc, binary), expected


@pytest.mark.parametrize("base", [True, False])
def test_sparse_accessors_substitute_their_values(base):
    from pimech.io.gltf import read_glb

    data, expected = _sparse_glb(base)
    np.testing.assert_array_equal(read_glb(data, "sparse.glb").vertices, expected)


def test_sparse_indices_out_of_range_or_unordered_are_refused():
    from pimech.io.gltf import read_glb

    data, _ = _sparse_glb(True)
    for bad in (np.array([4, 1], "<u2"), np.array([1, 6], "<u2")):
        tampered = data.replace(np.array([1, 4], "<u2").tobytes(), bad.tobytes())
        with pytest.raises(GeometryError, match="sparse indices"):
            read_glb(tampered, "sparse.glb")


def _instanced(copies: int, points: int) -> bytes:
    cloud = np.random.default_rng(1).normal(size=(points, 3)).astype("<f4").tobytes()
    return glb_of({"scenes": [{"nodes": [0]}],
                   "nodes": [{"children": list(range(1, copies + 1))}] + [
                       {"mesh": 0, "translation": [10.0 * k, 0, 0]} for k in range(copies)],
                   "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}]}],
                   "accessors": [{"bufferView": 0, "componentType": 5126, "count": points, "type": "VEC3"}],
                   "bufferViews": [{"buffer": 0, "byteLength": len(cloud)}], "buffers": [{"byteLength": len(cloud)}]},
                  cloud)


def test_instancing_is_bounded_by_what_a_file_holds():
    # Within the rule: a part instanced AMPLIFICATION times, or a tiny one instanced within FREE_ELEMENTS.
    points = FREE_ELEMENTS // 40
    assert pimech.load(_instanced(AMPLIFICATION, points), format="glb").vertices.shape[0] == AMPLIFICATION * points
    # Past it: four times as many copies, past both the file's share and FREE_ELEMENTS.
    with pytest.raises(GeometryError, match="more than the file may materialise"):
        pimech.load(_instanced(AMPLIFICATION * 4, points), format="glb")


@pytest.mark.limit_memory("64 MB")
def test_primitives_that_share_one_accessor_are_counted_each():
    # 4,000 primitives over one accessor of 1,000 points (12 kB): each would build its own copy.
    cloud = np.random.default_rng(2).normal(size=(1000, 3)).astype("<f4").tobytes()
    doc = {"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}] * 4000}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1000, "type": "VEC3"}],
           "bufferViews": [{"buffer": 0, "byteLength": len(cloud)}], "buffers": [{"byteLength": len(cloud)}]}
    with pytest.raises(GeometryError, match="mesh 0 would make the file materialise more than 1000000 elements"):
        pimech.load(glb_of(doc, cloud), format="glb")


def test_ply_face_indices_past_the_last_vertex_are_a_clear_error_with_colours():
    data = (b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
            b"property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\n"
            b"property list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n"
            b"0 1 0 0 0 255\n0 0 1 9 9 9\n3 0 1 9\n")
    with pytest.raises(GeometryError, match=r"face index \(9\) is out of range: the file has 4 vertices"):
        load_bytes(data, "ply", "colours.ply")


def _arrow_file(rows: int, batches: int = 1) -> bytes:
    import io

    import pyarrow as pa

    rotations = np.zeros(9 * rows) if rows > 1000 else np.tile(np.eye(3).ravel(), rows)  # zeros: 3 kB of zstd
    table = pa.table({"cam_R_m2c": pa.FixedSizeListArray.from_arrays(pa.array(rotations), 9),
                      "cam_t_m2c": pa.FixedSizeListArray.from_arrays(pa.array(np.zeros(3 * rows)), 3)})
    sink = io.BytesIO()
    with pa.ipc.new_file(sink, table.schema, options=pa.ipc.IpcWriteOptions(compression="zstd")) as writer:
        for _ in range(batches):
            writer.write_table(table)
    return sink.getvalue()


def test_an_arrow_file_is_bounded_by_its_decoded_size_before_it_is_decoded():
    data = _arrow_file(1_000_000)  # 96 MB of poses in a few kB of zstd
    assert len(data) < 64 * 1024
    with pytest.raises(TooLarge, match="decodes to more than"):
        read_file(data, "poses.arrow", Limits(decoded_bytes=1 << 20))
    with pytest.raises(TooLarge, match="more than 1000 poses"):
        read_file(data, "poses.arrow", Limits(poses=1000))
    assert read_file(_arrow_file(10), "poses.arrow", Limits(poses=1000, decoded_bytes=1 << 20)).table.num_rows == 10


def test_an_arrow_file_footer_that_names_one_batch_many_times_counts_each():
    from pimech.poseio._ipc import file_blocks

    data = _arrow_file(1000, batches=8)  # 8 batches of 96 kB each
    blocks = file_blocks(data)
    limits = Limits(decoded_bytes=200_000)
    first = next(b for b in blocks if b[1] > 0)
    # The footer's blocks, each made to name the first batch: one batch read eight times.
    size = struct.unpack_from("<i", data, len(data) - 10)[0]
    footer = bytearray(data[len(data) - 10 - size: len(data) - 10])
    packed = [struct.pack("<qi4xq", o, *m) for o, m in [(o, _split(data, o, n)) for o, n in blocks]]
    for block in packed[1:]:
        at = footer.find(block)
        assert at >= 0
        footer[at: at + 24] = packed[0]
    tampered = data[: len(data) - 10 - size] + bytes(footer) + data[len(data) - 10:]
    assert file_blocks(tampered) == [first] * len(blocks)
    for attack in (data, tampered):
        with pytest.raises(TooLarge, match="decodes to more than 200000 bytes"):
            read_file(attack, "poses.arrow", limits)


def _split(data: bytes, offset: int, length: int) -> tuple[int, int]:
    """``(metadata length, body length)`` of the message at ``offset`` of ``length`` bytes."""
    meta = 8 + struct.unpack_from("<i", data, offset + 4)[0]  # continuation marker, metadata size
    return meta, length - meta


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(count=st.integers(0, 2**62), cut=st.integers(0, 400), fmt=st.sampled_from(["ply", "off", "stl", "pcd"]))
@pytest.mark.limit_memory("64 MB")
def test_any_declared_count_costs_memory_in_proportion_to_the_bytes_present(count, cut, fmt):
    # A header whose count is anything, over at most 400 bytes of data: refused, or read, within a
    # bound that the bytes present set (the model file is < 1 kB: 64 MB is the readers' own working set).
    body = np.zeros(cut, np.uint8).tobytes()
    data = {
        "ply": f"ply\nformat binary_little_endian 1.0\nelement vertex {count}\nproperty float x\nproperty float y\n"
               f"property float z\nend_header\n".encode() + body,
        "off": f"OFF\n{count} {count} 0\n".encode() + b"0 0 0\n" * (cut // 6),
        "stl": b"\0" * 80 + struct.pack("<I", count % 2**32) + body,
        "pcd": f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {count}\nHEIGHT 1\n"
               f"POINTS {count}\nDATA binary\n".encode() + body,
    }[fmt]
    try:
        load_bytes(data, fmt, "declared")
    except GeometryError:
        pass


PCD_HEAD = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 1\nPOINTS 4\nDATA ascii\n"
PCD_BODY = b"0 0 0\n1 0 0\n0 1 0\n0 0 1\n"


@pytest.mark.parametrize(("line", "replacement"), [
    ("POINTS 4", "POINTS\x1d4"),  # a control byte Python splits at and Open3D does not
    ("POINTS 4", "POINTS"),        # a keyword without its value: Open3D reads whatever memory held
    ("COUNT 1 1 1", "COUN T 1 1 1"),
    ("POINTS 4", "points 4"),      # Open3D matches capitals only
    ("WIDTH 4", "WIDTHS 4"),       # Open3D matches by prefix
])
def test_a_pcd_header_is_admitted_only_when_open3d_reads_it_as_we_do(line, replacement):
    data = PCD_HEAD.replace(line, replacement).encode() + PCD_BODY
    with pytest.raises(GeometryError, match="PCD header"):
        load_bytes(data, "pcd", "cloud.pcd")
    assert load_bytes(PCD_HEAD.encode() + PCD_BODY, "pcd", "cloud.pcd").vertices.shape == (4, 3)


#: What reading a model may allocate: a working set for the reader's own tables, plus a multiple of
#: the file's bytes (the decoded arrays in float64 and int64, trimesh's merge and caches). The
#: targets allow 1 GiB for any file of 1 MiB; a reader is held far tighter, to proportion.
READ_WORKING_SET_MB = 32
READ_BYTES_PER_FILE_BYTE = 64


@pytest.fixture
def model_file(request, tmp_path) -> tuple[bytes, str]:
    """A bumpy torus (or a cloud) in a format and of a size, with this test's memory bound set from
    its bytes."""
    kind, fmt, size = request.param
    if kind == "mesh":
        data = write_mesh(*shapes.bumpy_torus(size), tmp_path / "torus", fmt).read_bytes()
    else:
        points = np.random.default_rng(size).normal(size=(size, 3))
        data = write_cloud(points, tmp_path / "cloud", fmt).read_bytes()
    bound = READ_WORKING_SET_MB + READ_BYTES_PER_FILE_BYTE * len(data) / 2**20
    request.node.add_marker(pytest.mark.limit_memory(f"{bound:.1f} MB"))
    return data, fmt.split("_")[0]


@pytest.mark.parametrize("model_file", [("mesh", fmt, faces) for fmt in ("ply", "ply_ascii", "obj", "stl", "off", "glb")
                                        for faces in (2_000, 100_000)]
                         + [("cloud", fmt, points) for fmt in CLOUD_FORMATS for points in (2_000, 100_000)],
                         indirect=True, ids=lambda p: f"{p[1]}-{p[2]}")
def test_reading_a_model_costs_memory_in_proportion_to_its_bytes(model_file):
    data, fmt = model_file
    assert load_bytes(data, fmt, f"model.{fmt}").vertices.shape[0] > 0
