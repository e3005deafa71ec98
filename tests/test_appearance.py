"""Symmetry as a camera sees it: coloured analytic shapes with known groups, in every colour format.

Each shape's group in the appearance convention is what its colouring
leaves of its shape's group; in the geometry convention it is the shape's.
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import open3d
import pytest
import trimesh
from PIL import Image
from scipy.spatial.transform import Rotation

import pimech
from pimech.appearance import colour_difference, linear_to_lab, linear_to_srgb8, srgb_to_linear
from pimech.errors import GeometryError, PimechWarning
from pimech.hashing import object_id
from pimech.io import load, load_bytes
from pimech.rotations import rotation_axis
from tests.support import coloured, corpus
from tests.support.browser import PAGE_TIMEOUT_MS, open_page
from tests.support.formats import write_mesh
from tests.support.servers import REDIS_URL

#: Each coloured shape: its group as a camera sees it, the model-frame axis of that group, and its
#: group as a shape.
SHAPES = {
    "box_one_face": ("C2", [1, 0, 0], "D2"),
    "cube_one_face": ("C4", [0, 0, 1], "O"),
    "cylinder_one_cap": ("C_inf", [0, 0, 1], "D_inf"),
    "cylinder_stripe": ("C2", [1, 0, 0], "D_inf"),
}


def _axis(report) -> np.ndarray:
    """The main axis of a report's group, in the model frame."""
    bop = report.bop_symmetries()
    if bop["symmetries_continuous"]:
        return np.asarray(bop["symmetries_continuous"][0]["axis"])
    angles = []
    for m in bop["symmetries_discrete"]:
        r = np.asarray(m).reshape(4, 4)[:3, :3]
        angles.append((np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)), rotation_axis(r)))
    return min(angles, key=lambda a: a[0])[1]  # the smallest turn: the main axis of C_n


def _parallel(a: np.ndarray, b: list[float], degrees: float = 1.0) -> bool:
    return abs(float(a @ np.asarray(b, float))) > np.cos(np.radians(degrees))


@pytest.mark.parametrize("name", list(SHAPES))
def test_a_coloured_shape_has_the_group_its_colour_leaves(name, tmp_path):
    group, axis, shape_group = SHAPES[name]
    path = tmp_path / f"{name}.ply"
    path.write_bytes(getattr(coloured, name)().ply())
    seen = pimech.analyze(path)
    assert seen.symmetry.convention == "appearance"
    assert seen.symmetry.name == group and not seen.symmetry.review
    assert _parallel(_axis(seen), axis)
    geometric = [a for a in seen.symmetry.alternatives if a["kind"] == "geometry"]
    assert [a["group"] for a in geometric] == [shape_group]  # offered, one click away, not flagged
    shape = pimech.analyze(path, convention="geometry")
    assert shape.symmetry.name == shape_group and shape.symmetry.convention == "geometry"


def test_the_geometric_alternative_is_the_geometry_conventions_answer(tmp_path):
    path = tmp_path / "box.ply"
    path.write_bytes(coloured.box_one_face().ply())
    offered = next(a for a in pimech.analyze(path).symmetry.alternatives if a["kind"] == "geometry")
    given = pimech.analyze(path, symmetries=offered["symmetries"])
    assert given.symmetry.name == "D2"


def _files(fmt: str, shape: coloured.Coloured, tmp_path) -> object:
    if fmt.startswith("obj"):
        return shape.obj_files(tmp_path, texture="texture.jpg" if fmt == "obj_jpeg" else "texture.png")
    if fmt == "bop_ply":
        return shape.bop_ply_files(tmp_path)
    if fmt == "gltf_file_texture":
        return shape.gltf_files(tmp_path)
    if fmt == "obj_materials":
        return shape.obj_material_files(tmp_path)
    written = {"glb_texture": ("model.glb", lambda: shape.glb(textured=True)),
               "glb_colours": ("model.glb", shape.glb), "off_face_colours": ("model.off", shape.off)}
    name, data = written.get(fmt, ("model.ply", shape.ply))
    (tmp_path / name).write_bytes(data())
    return tmp_path / name


@pytest.mark.parametrize("fmt", ["obj", "obj_jpeg", "obj_materials", "bop_ply", "glb_texture", "glb_colours",
                                 "gltf_file_texture", "off_face_colours"])
@pytest.mark.parametrize("name", list(SHAPES))
def test_every_colour_format_gives_the_same_group(name, fmt, tmp_path):
    group, axis, _ = SHAPES[name]
    path = _files(fmt, getattr(coloured, name)(), tmp_path)
    geometry = load(path)
    assert geometry.appearance is not None and geometry.appearance_problem is None
    report = pimech.analyze(path)
    assert report.symmetry.name == group and _parallel(_axis(report), axis)


def test_a_texture_is_read_where_its_coordinates_point():
    # The patch texture is red in its top-right quadrant only: a texture read mirrored in u or v
    # would colour the whole box grey, which carries no colour at all.
    shape = coloured.box_one_face()
    geometry = load_bytes(shape.glb(textured=True), "glb")
    assert geometry.appearance is not None
    red = geometry.appearance.lab(np.arange(geometry.faces.shape[0]), np.full((geometry.faces.shape[0], 3), 1 / 3))
    expected = linear_to_lab(srgb_to_linear(np.asarray(shape.colours) / 255.0))
    assert np.max(colour_difference(np.sort(red, axis=0), np.sort(expected, axis=0))) < 1.0


def test_colour_noise_without_a_pattern_changes_nothing(tmp_path):
    # ±4 of 255 per channel at every vertex: a few ΔE, as a scan's colour speckle.
    for shape, group in ((coloured.box_one_face(), "C2"), (_grey(coloured.box_one_face()), "D2")):
        noisy = shape.with_noise(4.0, seed=3)
        path = tmp_path / "noisy.ply"
        path.write_bytes(shape.ply(noisy.noisy))
        report = pimech.analyze(path)
        assert report.symmetry.name == group and not report.symmetry.review


def _grey(shape: coloured.Coloured) -> coloured.Coloured:
    return coloured.Coloured(shape.vertices, shape.faces, np.full_like(shape.colours, 128))


def test_an_obj_whose_material_has_no_texture_loads_without_a_word(tmp_path):
    # A plain MTL (Kd only, one colour) names no texture: nothing is missing, and one colour is none.
    path = _grey(coloured.box_one_face()).obj_material_files(tmp_path)
    geometry = load(path)
    assert geometry.appearance is None and geometry.appearance_problem is None


def test_a_uniform_colour_is_no_colour(tmp_path):
    path = tmp_path / "grey.ply"
    path.write_bytes(_grey(coloured.cube_one_face()).ply())
    assert load(path).appearance is None
    report = pimech.analyze(path)
    assert report.symmetry.convention == "geometry" and report.symmetry.name == "O"


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("name", ["cube_one_face", "cylinder_stripe"])
def test_a_moved_copy_with_its_colour_gets_the_same_group_and_frame(name, seed, tmp_path):
    # Their frames are chosen by their colour: as shapes they tie 24 ways, or in a whole circle.
    shape = getattr(coloured, name)()
    rotation = Rotation.random(random_state=seed).as_matrix()
    shift = np.random.default_rng(seed).normal(0, 5, 3)
    moved = shape.moved(rotation, shift)
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    a.write_bytes(shape.ply())
    b.write_bytes(moved.ply())
    ra, rb = pimech.analyze(a), pimech.analyze(b)
    assert ra.symmetry.name == rb.symmetry.name == SHAPES[name][0]
    # The same coloured surface in the PA frame: each face centre of the moved copy lies on the
    # original's surface, on a face of its own colour.
    scene = open3d.t.geometry.RaycastingScene()
    scene.add_triangles(open3d.core.Tensor(ra.model_to_principal_points(shape.vertices).astype(np.float32)),
                        open3d.core.Tensor(shape.faces.astype(np.uint32)))
    centres = rb.model_to_principal_points(moved.vertices[moved.faces].mean(axis=1))
    closest = scene.compute_closest_points(open3d.core.Tensor(centres.astype(np.float32)))
    gap = np.linalg.norm(closest["points"].numpy() - centres, axis=1)
    face = closest["primitive_ids"].numpy().astype(np.int64)
    assert gap.max() < 1e-5 * ra.diameter
    assert np.array_equal(shape.colours[face], moved.colours)


@pytest.mark.parametrize("backend", ["sqlite", "redis"])
def test_the_same_triangles_coloured_otherwise_are_another_object(backend, tmp_path):
    grey, red = tmp_path / "grey.ply", tmp_path / "red.ply"
    shape = coloured.cube_one_face()
    grey.write_bytes(_grey(shape).ply())
    red.write_bytes(shape.ply())
    cache = f"sqlite:///{tmp_path / 'reports.sqlite3'}" if backend == "sqlite" else REDIS_URL
    assert pimech.analyze(grey, cache=cache).symmetry.name == "O"
    assert pimech.analyze(red, cache=cache).symmetry.name == "C4"  # not the grey cube's report
    cli = subprocess.run([sys.executable, "-m", "pimech.cli", "analyze", str(red), "--json", "--cache", cache],
                         capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0 and json.loads(cli.stdout)["symmetry"]["group"] == "C4"
    # Found by its geometry (bytes, no file alias): still its own report.
    assert pimech.analyze(red.read_bytes(), format="ply", cache=cache).symmetry.name == "C4"
    assert pimech.analyze(grey.read_bytes(), format="ply", cache=cache).symmetry.name == "O"
    ids = {pimech.analyze(p, convention="geometry").object_id for p in (grey, red)}
    assert len(ids) == 1  # as shapes, one object


def test_a_changed_texture_is_another_object_even_with_the_same_model_file(tmp_path):
    shape = coloured.box_one_face()
    path = shape.obj_files(tmp_path)
    cache = f"sqlite:///{tmp_path / 'reports.sqlite3'}"
    assert pimech.analyze(path, cache=cache).symmetry.name == "C2"
    grey = np.zeros((64, 64, 3), dtype=np.uint8) + 128
    Image.fromarray(grey).save(tmp_path / "texture.png")
    assert pimech.analyze(path, cache=cache).symmetry.name == "D2"  # the OBJ's bytes did not change


def test_a_missing_texture_is_a_warning_or_under_the_appearance_convention_an_error(tmp_path):
    path = coloured.box_one_face().obj_files(tmp_path)
    (tmp_path / "texture.png").unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = pimech.analyze(path)
    assert report.symmetry.name == "D2" and report.symmetry.convention == "geometry"
    assert any(issubclass(w.category, PimechWarning) and "'texture.png'" in str(w.message) for w in caught)
    with pytest.raises(GeometryError, match=r"'texture\.png', which is missing"):
        pimech.analyze(path, convention="appearance")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pimech.analyze(path, convention="geometry").symmetry.name == "D2"  # asked for: no warning


def test_the_cli_says_a_missing_texture_in_one_line_and_exits_2(tmp_path):
    path = coloured.box_one_face().obj_files(tmp_path)
    (tmp_path / "texture.png").unlink()
    run = subprocess.run([sys.executable, "-m", "pimech.cli", "analyze", str(path), "--convention", "appearance"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "texture.png" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    run = subprocess.run([sys.executable, "-m", "pimech.cli", "analyze", str(path)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0 and run.stderr.strip().splitlines() == [
        f"pimech: warning: {path}: refers to 'texture.png', which is missing; its symmetry is judged by its "
        "shape alone"]


@pytest.mark.parametrize("fmt", ["obj", "glb_texture"])
def test_a_decompression_bomb_is_refused_before_it_is_decoded(fmt, tmp_path):
    shape = coloured.box_one_face()
    bomb = coloured.png_header_only(30000, 30000)  # 900 Mpixel: 2.5 GB decoded
    assert len(bomb) < 1000
    if fmt == "obj":
        path = shape.obj_files(tmp_path)
        (tmp_path / "texture.png").write_bytes(bomb)
        with pytest.raises(GeometryError, match="30000×30000 pixels"):
            load(path)
        run = subprocess.run([sys.executable, "-m", "pimech.cli", "analyze", str(path)], capture_output=True,
                             text=True, timeout=300)
        assert run.returncode == 2 and "30000×30000" in run.stderr and len(run.stderr.strip().splitlines()) == 1
    else:
        data = shape.glb(textured=True).replace(coloured.patch_texture(), bomb.ljust(len(coloured.patch_texture())))
        with pytest.raises(GeometryError, match="30000×30000 pixels"):
            load_bytes(data, "glb")


def test_a_reference_that_leaves_the_models_directory_is_refused(tmp_path):
    model = tmp_path / "inner"
    model.mkdir()
    path = coloured.box_one_face().obj_files(model)
    (model / "model.mtl").write_text("newmtl paint\nmap_Kd ../../secret.png\n")
    with pytest.raises(GeometryError, match="outside its directory"):
        load(path)


def test_a_model_without_colour_is_judged_alike_in_both_conventions(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box((1, 2, 3)).export(path)
    a, g = pimech.analyze(path, convention="appearance"), pimech.analyze(path, convention="geometry")
    assert a.object_id == g.object_id and a.symmetry.name == g.symmetry.name == "D2"
    assert a.symmetry.convention == "geometry"


def test_the_review_page_draws_colour_and_is_settled_by_keys(browser, tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / "box.ply").write_bytes(coloured.box_one_face().ply())
    mug = corpus.Sample(next(f for f in corpus.FAMILIES if f.name == "mug"), 0, 1.0, "mesh").shape()
    write_mesh(*mug, folder / "mug", "ply")
    page_file = tmp_path / "review.html"
    made = subprocess.run([sys.executable, "-m", "pimech.cli", "review", str(folder), "--out", str(page_file), "--all",
                           "--cache", "off", "--jobs", "1"], capture_output=True, text=True, timeout=600)
    assert made.returncode == 0, made.stderr
    page, errors, outside = open_page(browser, page_file.as_uri(), ("file:", "data:", "blob:"))
    try:
        page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
        assert page.get_attribute("body", "data-ready") == "true" and errors == [] and outside == []
        box, flagged = page.locator("article[data-key='box']"), page.locator("article.flagged")
        assert box.locator("button[data-layer='own']").count() == 1  # drawn in its own colours on request
        assert box.locator("button[data-layer='colour'][aria-pressed='true']").count() == 1
        for article in (box, flagged.first):  # pressed: the chosen (reported) group; dashed: the one shown
            pressed = article.locator(".choices button.choice[aria-pressed='true']")
            assert pressed.count() == 1
            assert pressed.get_attribute("data-group") == article.get_attribute("data-chosen") == \
                article.locator(".choices button.choice").first.get_attribute("data-group")
            shown = article.locator(".choices button.look[aria-current='true']")
            assert shown.count() == 1 and shown.get_attribute("data-group") == article.get_attribute("data-shown")
            assert article.locator("table").inner_text().startswith(f"group\t{article.get_attribute('data-shown')}")
        assert box.get_attribute("data-shown") == box.get_attribute("data-chosen")  # unflagged: nothing at stake
        page.keyboard.press("1")  # the first model is the flagged one, current from the start
        first = flagged.first.locator(".choices button").first.get_attribute("data-group")
        assert flagged.first.get_attribute("data-chosen") == first
        assert page.inner_text("#decided").startswith("1 decided · 0 flagged left")
        box.locator("button[data-layer='own']").click()
        assert box.locator("button[data-layer='own'][aria-pressed='true']").count() == 1
    finally:
        page.close()


def test_an_off_file_carries_vertex_or_face_colours():
    # trimesh reads neither: pimech reads COFF's and the numbers after a vertex or a face.
    vertex = b"COFF\n4 4 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n0 0 1 9 9 9 255\n" \
             b"3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"
    face = (b"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
            b"3 0 2 1 1.0 0 0\n3 0 1 3 0 1.0 0\n3 0 3 2 0 0 1.0\n3 1 2 3 0.5 0.5 0.5\n")
    a, b = load_bytes(vertex, "off").appearance, load_bytes(face, "off").appearance
    assert a is not None and a.kind == "vertex_colors"
    assert b is not None and b.kind == "face_colors"
    # Each face keeps its own colour through clean-up, whatever the order the faces end in.
    keys = {tuple(k[0]) for k in b.corner_key()}
    assert keys == {(255, 0, 0), (0, 255, 0), (0, 0, 255), (128, 128, 128)}
    assert load_bytes(face.replace(b" 1.0 0 0\n", b"\n", 1), "off").appearance is None  # not every face: none


def test_corner_colours_follow_their_vertices_when_a_mesh_is_turned_outwards():
    colours = {(0.0, 0.0, 0.0): (255, 0, 0), (1.0, 0.0, 0.0): (0, 255, 0), (0.0, 1.0, 0.0): (0, 0, 255),
               (0.0, 0.0, 1.0): (9, 9, 9)}
    rows = "".join(f"{x} {y} {z} {r} {g} {b} 255\n" for (x, y, z), (r, g, b) in colours.items())
    inwards = f"COFF\n4 4 0\n{rows}3 0 1 2\n3 0 3 1\n3 0 2 3\n3 1 3 2\n".encode()
    geometry = load_bytes(inwards, "off")
    assert geometry.normalization.flipped and geometry.appearance is not None
    keys = geometry.appearance.corner_key()
    for j, face in enumerate(geometry.faces):
        for k, vertex in enumerate(face):
            assert tuple(keys[j, k]) == colours[tuple(float(c) for c in geometry.vertices[vertex])]


def test_a_texture_that_does_not_decode_is_named_like_a_missing_one(tmp_path):
    path = coloured.box_one_face().obj_files(tmp_path)
    good = (tmp_path / "texture.png").read_bytes()
    (tmp_path / "texture.png").write_bytes(good[:60])  # a PNG header, then nothing to decode
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert pimech.analyze(path).symmetry.name == "D2"
    assert any("texture" in str(w.message) for w in caught if issubclass(w.category, PimechWarning))
    with pytest.raises(GeometryError, match="texture"):
        pimech.analyze(path, convention="appearance")


@pytest.mark.parametrize("name", ["cylinder_one_cap", "box_one_face"])
def test_shading_baked_in_by_a_side_light_changes_nothing(name, tmp_path):
    # Each face lit by one light from the side: 0.6-1.0 of its albedo (linear light), the shading
    # the colour comparison discounts (thresholds.colour_shading); the grey patch on the red
    # model still counts (a saturated colour is where shading moves CIELAB most).
    shape = getattr(coloured, name)()
    red = np.all(shape.colours == coloured.RED, axis=1)
    shape = coloured.Coloured(shape.vertices, shape.faces,
                              np.where(red[:, None], np.array(coloured.GREY), np.array(coloured.RED)).astype(np.uint8))
    corners = shape.vertices[shape.faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    light = np.array([0.6, 0.3, 0.74]) / np.linalg.norm([0.6, 0.3, 0.74])
    shade = 0.6 + 0.4 * np.clip(normals @ light, 0.0, 1.0)
    lit = linear_to_srgb8(srgb_to_linear(shape.colours / 255.0) * shade[:, None])
    path = tmp_path / "lit.ply"
    path.write_bytes(coloured.Coloured(shape.vertices, shape.faces, lit).ply())
    report = pimech.analyze(path)
    assert report.symmetry.name == SHAPES[name][0] and not report.symmetry.review


# ------------------------------------------------------------------ point clouds
# The same coloured shapes sampled as clouds, as an RGB-D scan or a reconstruction gives them: judged
# by their colour as their meshes are, and by their shape without it.

@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("name", list(SHAPES))
def test_a_coloured_cloud_has_the_group_its_colour_leaves(name, seed):
    group, axis, shape_group = SHAPES[name]
    cloud = coloured.sampled(getattr(coloured, name)(), seed=seed)
    seen = pimech.analyze(cloud.ply(), format="ply")
    assert seen.kind == "point_cloud" and seen.symmetry.convention == "appearance"
    assert seen.symmetry.name == group and not seen.symmetry.review
    # Where the colour alone fixes the axis, a random sampling fixes it to about a degree (the
    # stripe's colour moment over 20k random points); 2° moves the cylinder's farthest points by
    # 0.039, inside the distance tolerance (0.044): an axis the decision itself cannot tell apart.
    assert _parallel(_axis(seen), axis, degrees=2.0)
    assert [a["group"] for a in seen.symmetry.alternatives if a["kind"] == "geometry"] == [shape_group]
    bare = pimech.analyze(cloud.ply(coloured=False), format="ply")
    assert bare.symmetry.convention == "geometry" and bare.symmetry.name == shape_group


def test_every_cloud_format_carries_the_same_colours():
    cloud = coloured.sampled(coloured.box_one_face(), count=3000)
    reference = load_bytes(cloud.ply(), "ply").appearance
    assert reference is not None and reference.kind == "point_colors"
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(3000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    for data, fmt in [(cloud.xyz(), "xyz"), (cloud.xyz(fractions=True), "xyz"), (cloud.pcd(), "pcd"),
                      (cloud.xyz(normals=normals), "xyz")]:
        appearance = load_bytes(data, fmt).appearance
        assert appearance is not None
        assert np.array_equal(linear_to_srgb8(appearance.corner_colours), linear_to_srgb8(reference.corner_colours))


def test_columns_that_are_no_colour_are_not_read_as_one():
    cloud = coloured.sampled(coloured.box_one_face(), count=3000)
    normals = np.random.default_rng(1).normal(size=(3000, 3))
    table = np.hstack([cloud.points, normals / np.linalg.norm(normals, axis=1, keepdims=True)])
    plain = "\n".join(" ".join(f"{x:.7g}" for x in row) for row in table).encode()
    assert load_bytes(plain, "xyz").appearance is None  # x y z nx ny nz: a normal has negative parts
    grey = coloured.ColouredCloud(cloud.points, np.full_like(cloud.colours, 128))
    assert load_bytes(grey.ply(), "ply").appearance is None  # one colour everywhere is none


def test_a_coloured_cloud_is_another_object_only_in_the_appearance_convention():
    cloud = coloured.sampled(coloured.box_one_face(), count=3000)
    recoloured = coloured.ColouredCloud(cloud.points, cloud.colours[::-1].copy())
    geometry, other = load_bytes(cloud.ply(), "ply"), load_bytes(recoloured.ply(), "ply")
    shuffled = np.random.default_rng(2).permutation(len(cloud.points))
    reordered = load_bytes(coloured.ColouredCloud(cloud.points[shuffled], cloud.colours[shuffled]).ply(), "ply")
    key = {"convention": "appearance"}
    assert object_id(geometry, key) != object_id(other, key)
    assert object_id(geometry, key) == object_id(reordered, key)  # a cloud is the set of its points
    shape = {"convention": "geometry"}
    assert object_id(geometry, shape) == object_id(other, shape)


@pytest.mark.parametrize("seed", [3, 4])
def test_a_moved_coloured_cloud_gets_the_same_group_and_frame(seed):
    shape = coloured.cylinder_stripe()
    rotation = Rotation.random(random_state=seed).as_matrix()
    shift = np.random.default_rng(seed).normal(0, 5, 3)
    cloud = coloured.sampled(shape, seed=seed)
    moved = coloured.ColouredCloud(cloud.points @ rotation.T + shift, cloud.colours)
    ra = pimech.analyze(cloud.ply(), format="ply")
    rb = pimech.analyze(moved.ply(), format="ply")
    assert ra.symmetry.name == rb.symmetry.name == "C2"
    # The stripe's centre lies on the PA frame's same axis in both (its direction fixed by the colour).
    red = np.all(cloud.colours == coloured.RED, axis=1)
    ca = ra.model_to_principal_points(cloud.points[red]).mean(axis=0)
    cb = rb.model_to_principal_points(moved.points[red]).mean(axis=0)
    assert np.linalg.norm(ca - cb) < 1e-3 * ra.diameter
