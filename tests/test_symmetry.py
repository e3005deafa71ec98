"""The symmetry zoo: analytic shapes with known groups, moved and saved in every
format; noisy clouds; both sides of the tolerance; BOP export checked
geometrically, independently of the detector."""

import numpy as np
import open3d as o3d
import pytest
import shapes
import trimesh
from formats import MESH_FORMATS, write_cloud, write_mesh

import pimech
from pimech.deviation import surface_samples
from pimech.rotations import axis_angle

ZOO = {
    "asymmetric": (shapes.asymmetric(), "C1", 1),
    "c2_shape": (shapes.c2_shape(), "C2", 2),
    "box": (shapes.box(1, 2, 3), "D2", 4),
    "cone": (shapes.cone(), "C_inf", None),
    "cylinder": (shapes.cylinder(), "D_inf", None),
    "sphere": (shapes.sphere(4), "SO3", None),
    "cube": (shapes.cube(), "O", 24),
    "tetrahedron": (shapes.tetrahedron(), "T", 12),
    "icosahedron": (shapes.icosahedron(), "I", 60),
    "twisted_c5_chiral": (shapes.cyclic(5), "C5", 5),
    "twisted_c7_chiral": (shapes.cyclic(7), "C7", 7),
    "twisted_prism_d5": (shapes.prism(5, twist=0.6, layers=6), "D5", 10),
}
for n in range(3, 13):
    ZOO[f"prism_{n}"] = (shapes.prism(n), f"D{n}", 2 * n)
    ZOO[f"pyramid_{n}"] = (shapes.pyramid(n), f"C{n}", n)


@pytest.mark.parametrize("fmt", MESH_FORMATS)
@pytest.mark.parametrize("name", list(ZOO))
def test_zoo_moved_and_saved(tmp_path, name, fmt):
    shape, group, order = ZOO[name]
    seed = list(ZOO).index(name) * len(MESH_FORMATS) + MESH_FORMATS.index(fmt)
    q, d = shapes.random_motion(seed, shift=20.0)
    moved = shapes.moved(shape, q, d)
    path = write_mesh(*moved, tmp_path / name, fmt)
    report = pimech.analyze(path)
    sym = report.symmetry
    assert sym.name == group
    assert sym.order == order
    if order is not None:
        assert len(sym.discrete) == order
    check_bop_export(report, moved)
    d = report.to_dict()
    assert d["symmetry"]["group"] == group
    assert d["symmetry"]["tolerance"] == pytest.approx(0.025 * report.diameter)
    assert len(d["bop"]["symmetries_discrete"]) == (len(sym.discrete) - 1)


def check_bop_export(report, shape):
    """Every exported symmetry maps the model onto itself (point-to-surface)."""
    v, f = shape
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    pts = surface_samples(v, f, 3000)
    bop = report.to_dict()["bop"]

    def worst(mapped):
        return float(scene.compute_distance(o3d.core.Tensor(mapped.astype(np.float32))).numpy().max())

    limit = 0.01 * report.diameter
    for m in bop["symmetries_discrete"]:
        t = np.array(m).reshape(4, 4)
        np.testing.assert_allclose(t[3], [0, 0, 0, 1])
        assert worst(pts @ t[:3, :3].T + t[:3, 3]) < limit
    for c in bop["symmetries_continuous"]:
        axis, offset = np.array(c["axis"]), np.array(c["offset"])
        for angle in np.radians([13.0, 97.0, 211.0]):
            r = axis_angle(axis, angle)
            assert worst((pts - offset) @ r.T + offset) < limit


def noisy_cloud(shape, n=20000, noise=0.003, seed=0):
    v, f = shape
    pts = surface_samples(v, f, n)
    diam = np.linalg.norm(v.max(0) - v.min(0))
    return pts + np.random.default_rng(seed).normal(size=pts.shape) * noise * diam


@pytest.mark.parametrize("name, group, fmt", [
    ("box", "D2", "npy"), ("prism_6", "D6", "pcd"), ("cylinder", "D_inf", "xyz"),
    ("cone", "C_inf", "ply"), ("pyramid_5", "C5", "pcd_ascii"), ("asymmetric", "C1", "npy"),
    ("prism_7", "D7", "xyz"), ("cube", "O", "npy"), ("tetrahedron", "T", "pcd"),
    ("icosahedron", "I", "ply"),
])
def test_noisy_point_clouds(tmp_path, name, group, fmt):
    shape = ZOO[name][0]
    q, d = shapes.random_motion(3)
    cloud = noisy_cloud(shapes.moved(shape, q, d))
    path = write_cloud(cloud, tmp_path / name, fmt)
    assert pimech.analyze(path).symmetry.name == group


def cylinder_with_knob(size_fraction):
    v, f = shapes.cylinder(0.5, 2.0)
    diam = np.sqrt(1.0 + 4.0)
    s = size_fraction * diam
    knob = trimesh.creation.box((s, s, s))
    knob.apply_translation([0.5 + s / 2 - 0.01 * s, 0, 0.3])
    return np.concatenate([v, knob.vertices]), np.concatenate([f, knob.faces + len(v)])


def test_small_detail_does_not_break_symmetry():
    assert pimech.analyze(cylinder_with_knob(0.01)).symmetry.name == "D_inf"


def test_large_feature_breaks_symmetry():
    # A 5% knob at height 0.3 leaves no symmetry; at mid-height it leaves one flip.
    assert pimech.analyze(cylinder_with_knob(0.05)).symmetry.name == "C1"


def test_tolerance_option_changes_the_decision():
    shape = cylinder_with_knob(0.05)
    assert pimech.analyze(shape, tolerance=0.2).symmetry.name == "D_inf"


def test_report_axes_profiles():
    report = pimech.analyze(shapes.prism(5))
    axes = report.to_dict()["symmetry"]["axes"]
    main = [a for a in axes if a["fold"] == 5]
    assert main and main[0]["type"] == "discrete"
    prof = main[0]["profile"]
    assert 72.0 in [round(a, 9) for a in prof["angles_deg"]]
    at72 = prof["chamfer"][[round(a, 9) for a in prof["angles_deg"]].index(72.0)]
    assert at72 < 5e-3 * report.diameter and at72 < 0.05 * max(prof["chamfer"])


@pytest.mark.parametrize("name", ["prism_6", "prism_5", "pyramid_7", "box", "cube", "twisted_c7_chiral"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frame_with_symmetry_is_equivariant(name, seed):
    from scipy.spatial import cKDTree

    shape = ZOO[name][0]
    a = pimech.analyze(shape)
    q, d = shapes.random_motion(seed + 10)
    moved = shapes.moved(shape, q, d)
    b = pimech.analyze(moved)
    x, y = a.model_to_principal_points(shape[0]), b.model_to_principal_points(moved[0])
    assert cKDTree(x).query(y)[0].max() < 1e-6 * a.diameter
    np.testing.assert_allclose(np.array(a.symmetry.discrete).round(6).sum(axis=0),
                               np.array(b.symmetry.discrete).round(6).sum(axis=0), atol=1e-5)


def test_dihedral_frame_puts_x_on_a_twofold_axis():
    report = pimech.analyze(shapes.prism(6, h=0.3))
    flip = axis_angle(np.array([1.0, 0.0, 0.0]), np.pi)
    assert any(np.abs(s - flip).max() < 1e-6 for s in report.symmetry.discrete)


def test_sparse_cloud_is_decided_strictly():
    # 14 points of a random polytope: the sampling floor is a third of the size,
    # and must not make every rotation look like a symmetry.
    v, _ = shapes.asymmetric()
    assert pimech.analyze(v).symmetry.name == "C1"


def test_cylinder_with_isotropic_inertia_is_d_inf():
    # Surface inertia of a closed cylinder is isotropic at h ≈ 1.6697 r: the
    # axis is then no eigen-direction at all and must be found by search.
    from scipy.optimize import brentq

    def gap(h):
        side, cap = 2 * np.pi * h, np.pi
        return side + cap - (side * (0.5 + h * h / 12) + 2 * cap * (0.25 + h * h / 4))

    shape = shapes.cylinder(1.0, brentq(gap, 0.1, 5.0), sections=128)
    q, d = shapes.random_motion(4)
    report = pimech.analyze(shapes.moved(shape, q, d))
    assert report.frame.degeneracy == "isotropic"
    assert report.symmetry.name == "D_inf"
    check_bop_export(report, shapes.moved(shape, q, d))


@pytest.mark.parametrize("name", ["cone", "pyramid_7"])
def test_noisy_cloud_frame_follows_the_refined_axis(name):
    """The symmetry axis found on a noisy cloud is a PA axis, not the noisy eigenvector."""
    q, d = shapes.random_motion(5)
    report = pimech.analyze(noisy_cloud(shapes.moved(ZOO[name][0], q, d)))
    main = [a for a in report.symmetry.axes if a.type != "none" and (a.fold or 99) > 2]
    assert main
    axis = np.abs(main[0].axis)
    assert axis.max() > 1 - 1e-9
    for s in report.symmetry.discrete:  # group elements keep that axis fixed
        np.testing.assert_allclose(np.abs(s @ main[0].axis), axis, atol=1e-9)
