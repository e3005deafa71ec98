"""Loading every format, textured models, and every validation error."""

import numpy as np
import pytest
import shapes
from formats import CLOUD_FORMATS, MESH_FORMATS, textured_glb, textured_obj, write_cloud, write_mesh

import pimech


@pytest.fixture(scope="module")
def mesh():
    return shapes.asymmetric()


@pytest.mark.parametrize("fmt", MESH_FORMATS)
def test_mesh_formats_round_trip(tmp_path, mesh, fmt):
    path = write_mesh(*mesh, tmp_path / "model", fmt)
    g = pimech.load(path)
    assert g.kind == "mesh"
    ref = pimech.analyze(mesh, symmetry=False)
    got = pimech.analyze(path, symmetry=False)
    single = fmt not in ("obj", "off")  # stored as float32
    atol = 1e-5 if single else 1e-9
    np.testing.assert_allclose(got.centroid, ref.centroid, atol=atol)
    np.testing.assert_allclose(got.rotation, ref.rotation, atol=1e-4 if single else 1e-8)


@pytest.mark.parametrize("fmt", CLOUD_FORMATS)
def test_cloud_formats(tmp_path, fmt):
    pts = np.random.default_rng(2).normal(size=(400, 3)) * [1, 2, 3]
    path = write_cloud(pts, tmp_path / "cloud", fmt)
    g = pimech.load(path)
    assert g.kind == "point_cloud" and g.vertices.shape == (400, 3)
    np.testing.assert_allclose(g.vertices, pts, atol=1e-5)


def test_bytes_need_a_format(mesh, tmp_path):
    data = write_mesh(*mesh, tmp_path / "m", "ply").read_bytes()
    assert pimech.load(data, format="ply").kind == "mesh"
    with pytest.raises(pimech.FormatError, match="declared format"):
        pimech.load(data)


def test_textured_obj_without_its_files(tmp_path, mesh):
    g = pimech.load(textured_obj(*mesh, tmp_path / "textured.obj"))
    assert g.faces.shape[0] == mesh[1].shape[0]


def test_textured_glb_with_missing_image_and_node_transform(tmp_path, mesh):
    path = textured_glb(*mesh, tmp_path / "textured.glb", translation=(10.0, 0.0, 0.0))
    g = pimech.load(path)
    assert g.faces.shape[0] == mesh[1].shape[0]
    np.testing.assert_allclose(g.vertices.mean(axis=0), mesh[0].mean(axis=0) + np.array([10.0, 0, 0]),
                               atol=1e-5)


def test_scene_is_flattened(tmp_path):
    import trimesh

    a = trimesh.creation.box((1, 1, 1))
    b = trimesh.creation.box((1, 1, 1))
    b.apply_translation([5, 0, 0])
    scene = trimesh.Scene([a, b])
    path = tmp_path / "scene.glb"
    path.write_bytes(scene.export(file_type="glb"))
    g = pimech.load(path)
    assert g.faces.shape[0] == 24
    np.testing.assert_allclose(g.vertices.mean(axis=0), [2.5, 0, 0], atol=1e-6)


def test_zero_area_faces_are_dropped_and_counted(mesh):
    v, f = mesh
    f2 = np.concatenate([f, [[0, 0, 1], [2, 2, 2]]])
    g = pimech.load((v, f2))
    assert g.dropped_faces == 2 and g.faces.shape[0] == f.shape[0]
    assert pimech.analyze((v, f2), symmetry=False).dropped_faces == 2


BAD_FILES = {
    "empty.ply": (b"", "file is empty"),
    "truncated.ply": (b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n"
                      b"property float y\nproperty float z\nend_header\n" + b"\0" * 40, "ply"),
    "nan.xyz": (b"0 0 0\n1 0 0\n0 1 0\nnan 0 1\n", "non-finite"),
    "three.xyz": (b"0 0 0\n1 0 0\n0 1 0\n", "at least 4"),
    "flat.xyz": (b"0 0 0\n1 0 0\n0 1 0\n1 1 0\n2 3 0\n", "coplanar"),
    "line.xyz": (b"0 0 0\n1 1 1\n2 2 2\n3 3 3\n", "collinear"),
    "same.xyz": (b"1 1 1\n1 1 1\n1 1 1\n1 1 1\n", "coincide"),
    "huge.xyz": (b"0 0 0\n1e13 0 0\n0 1 0\n0 0 1\n", "exceeds"),
    "text.xyz": (b"0 0 0\n1 0 zero\n", "not numeric"),
    "bad.npy": (b"\x93NUMPY garbage", "not a valid .npy"),
    "bad.pcd": (b"hello", "not a PCD"),
    "model.dae": (b"<xml/>", "unsupported format"),
    "bad_index.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n", "out of bounds"),
    "bad_index.ply": (b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                      b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                      b"end_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 9\n", "out of range"),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_files_raise_one_clear_error(tmp_path, name):
    data, message = BAD_FILES[name]
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(pimech.PimechError, match=message) as info:
        pimech.analyze(path, symmetry=False)
    assert str(path) in str(info.value)


def test_npy_wrong_shape(tmp_path):
    path = tmp_path / "pts.npy"
    np.save(path, np.zeros((10, 2)))
    with pytest.raises(pimech.GeometryError, match=r"shape \(10, 2\)"):
        pimech.load(path)


def test_array_errors(mesh):
    v, _f = mesh
    with pytest.raises(pimech.GeometryError, match="out of range"):
        pimech.load((v, np.array([[0, 1, len(v)]])))
    with pytest.raises(pimech.GeometryError, match="expected \\(m, 3\\)"):
        pimech.load((v, np.array([[0, 1, 2, 3]])))
    with pytest.raises(pimech.GeometryError, match="every face has zero area"):
        pimech.load((v, np.array([[0, 0, 1], [2, 3, 3]])))
    with pytest.raises(pimech.GeometryError, match="expected \\(n, 3\\)"):
        pimech.load(np.zeros((5, 2)))


def test_bad_options(mesh):
    with pytest.raises(pimech.OptionError, match="unknown mass model"):
        pimech.analyze(mesh, inertia="density")
    with pytest.raises(pimech.OptionError, match="point cloud"):
        pimech.analyze(np.random.default_rng(0).normal(size=(10, 3)), inertia="surface")
    with pytest.raises(pimech.OptionError, match="tolerance"):
        pimech.analyze(mesh, tolerance=2.0)


def test_object_id_is_stable_and_content_based(tmp_path, mesh):
    import subprocess
    import sys

    path = write_mesh(*mesh, tmp_path / "m", "ply")
    a = pimech.analyze(path, symmetry=False).object_id
    b = pimech.analyze(path.read_bytes(), format="ply", symmetry=False).object_id
    other_process = subprocess.run(
        [sys.executable, "-c",
         f"import pimech; print(pimech.analyze({str(path)!r}, symmetry=False).object_id)"],
        capture_output=True, text=True, check=True).stdout.strip()
    c = pimech.analyze(path, symmetry=False, inertia="vertices").object_id
    assert a == b == other_process != c and len(a) == 32
    v, f = mesh
    assert pimech.analyze((v + 1e-6, f), symmetry=False).object_id != pimech.analyze(
        mesh, symmetry=False).object_id
