"""Loading every format, textured models, and every validation error."""

import numpy as np
import pytest

import pimech
from tests.support import shapes
from tests.support.bad_files import BAD_FILES
from tests.support.formats import (
    CLOUD_FORMATS,
    MESH_FORMATS,
    glb,
    huge_npy_header,
    textured_glb,
    textured_obj,
    write_cloud,
    write_mesh,
)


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
    with pytest.raises(pimech.OptionError, match="inertia: must be one of surface"):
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


# ------------------------------------------------------------ welding and same geometry
def test_stl_is_welded_and_has_the_id_of_the_same_mesh_as_ply(tmp_path):
    v, f = shapes.prism(7)
    stl = pimech.load(write_mesh(v, f, tmp_path / "m", "stl"))
    ply = pimech.load(write_mesh(v, f, tmp_path / "m", "ply"))
    assert stl.vertices.shape == ply.vertices.shape == v.shape  # 3 corners per face became shared
    assert stl.normalization.welded_vertices == 3 * len(f) - len(v)
    ids = {pimech.analyze(write_mesh(v, f, tmp_path / "m", fmt), symmetry=False).object_id
           for fmt in ("stl", "stl_ascii", "ply", "ply_ascii", "obj", "off", "glb")}
    assert len(ids) == 1


def test_volume_model_works_on_stl_soups(tmp_path):
    v, f = shapes.box(1, 2, 3)
    report = pimech.analyze(write_mesh(v, f, tmp_path / "box", "stl"), inertia="volume", symmetry=False)
    assert report.mass == pytest.approx(6.0, rel=1e-6)


def test_id_ignores_order_numbering_and_starting_corner():
    v, f = shapes.asymmetric()
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(v))
    inverse = np.argsort(perm)
    f2 = inverse[f][rng.permutation(len(f))]
    f2 = np.roll(f2, 1, axis=1)  # another starting corner, same orientation
    a = pimech.analyze((v, f), symmetry=False).object_id
    assert pimech.analyze((v[perm], f2), symmetry=False).object_id == a
    assert pimech.analyze((v, f[:, ::-1]), symmetry=False).object_id == a  # reoriented outwards on load
    assert pimech.analyze((v * (1 + 1e-5), f), symmetry=False).object_id != a


def test_inside_out_closed_mesh_is_oriented():
    v, f = shapes.box(1, 2, 3)
    g = pimech.load((v, f[:, ::-1]))
    assert g.normalization.flipped
    report = pimech.analyze((v, f[:, ::-1]), inertia="volume", symmetry=False)
    assert report.mass == pytest.approx(6.0) and report.normalization.flipped


def test_duplicate_and_degenerate_faces_are_dropped_and_counted():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]] * 2500 + [[0, 0, 1]])
    g = pimech.load((v, f))
    assert g.faces.shape == (4, 3)
    assert g.normalization.duplicate_faces == 9996 and g.normalization.degenerate_faces == 1


def test_coordinates_must_be_numbers():
    with pytest.raises(pimech.GeometryError, match="booleans"):
        pimech.load(np.ones((5, 3), dtype=bool))
    with pytest.raises(pimech.GeometryError, match="strings"):
        pimech.load([["1", "2", "3"]] * 5)
    with pytest.raises(pimech.GeometryError, match="time spans"):
        pimech.load(np.zeros((5, 3), dtype="timedelta64[s]"))


def test_npy_header_is_checked_before_allocating(tmp_path):
    path = tmp_path / "huge.npy"
    path.write_bytes(huge_npy_header())
    with pytest.raises(pimech.GeometryError, match="declares shape"):
        pimech.load(path)


@pytest.mark.timeout(20)
def test_gltf_nested_chain_is_flattened_in_one_pass():
    # 300 nested nodes, each instancing the mesh one step further along x
    # (trimesh's flattening needed minutes for this file).
    chain = [{"children": [i + 1], "mesh": 0, "translation": [2.0, 0, 0]} for i in range(300)] + [{"mesh": 0}]
    g = pimech.load(glb(chain), format="glb")
    # The last node adds no translation: its instance coincides with its parent's.
    assert g.faces.shape[0] == 4 * 300 and g.normalization.duplicate_faces == 4
    np.testing.assert_allclose(g.vertices[:, 0].max(), 2.0 * 300 + 1.0, rtol=1e-6)


@pytest.mark.parametrize("nodes, scene, message", [
    ([{"children": [1], "mesh": 0}, {"children": [0]}], (0,), "reached twice"),
    ([{"children": [2], "mesh": 0}, {"children": [2]}, {"mesh": 0}], (0, 1), "reached twice"),
    ([{"children": [7], "mesh": 0}], (0,), "out of range"),
    ([{"mesh": 3}], (0,), "out of range"),
    ([{"mesh": 0, "matrix": [1, 2]}], (0,), "invalid transform"),
])
def test_gltf_bad_node_graphs(nodes, scene, message):
    with pytest.raises(pimech.GeometryError, match=message):
        pimech.load(glb(nodes, scene), format="glb")
