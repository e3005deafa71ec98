"""Symmetry detection: the analytic zoo (moved, saved), noisy clouds, details
that do and do not break symmetry, real-like parts, the frame that follows
the symmetry; every exported BOP symmetry checked geometrically, independently
of the detector."""

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

import pimech
from pimech.rotations import axis_angle
from pimech.symmetry import can_contain
from pimech.symmetry.oracle import surface_samples
from tests.support import shapes
from tests.support.formats import MESH_FORMATS, write_cloud, write_mesh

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


def check_bop_export(report, shape, mean_limit=0.002, within=0.02, share=0.995):
    """Every exported symmetry maps the model onto itself: exact point-to-surface
    distances of the mapped surface, mean and the share within ``within`` diameters."""
    v, f = shape
    scene = o3d.t.geometry.RaycastingScene()
    centre = v.mean(axis=0)
    scene.add_triangles(o3d.core.Tensor((v - centre).astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    pts = surface_samples(v, f, 3000, seed=99)

    def check(mapped):
        d = scene.compute_distance(o3d.core.Tensor((mapped - centre).astype(np.float32))).numpy()
        assert d.mean() <= mean_limit * report.diameter
        assert (d <= within * report.diameter).mean() >= share

    bop = report.to_dict()["bop"]
    for m in bop["symmetries_discrete"]:
        t = np.array(m).reshape(4, 4)
        np.testing.assert_allclose(t[3], [0, 0, 0, 1])
        check(pts @ t[:3, :3].T + t[:3, 3])
    for c in bop["symmetries_continuous"]:
        axis, offset = np.array(c["axis"]), np.array(c["offset"])
        for angle in np.radians([13.0, 97.0, 211.0]):
            r = axis_angle(axis, angle)
            check((pts - offset) @ r.T + offset)


def check_group(report, group, order):
    sym = report.symmetry
    assert sym.name == group
    assert sym.order == order
    if order is not None:
        assert len(sym.discrete) == order
    d = report.to_dict()
    assert d["symmetry"]["group"] == group and d["symmetry"]["source"] == "detected"
    assert d["symmetry"]["tolerance"] == pytest.approx(0.02 * report.diameter)
    assert len(d["bop"]["symmetries_discrete"]) == len(sym.discrete) - 1


@pytest.mark.parametrize("name", list(ZOO))
def test_zoo_moved_and_saved(tmp_path, name):
    """Every shape, moved rigidly, in one of the mesh formats (they take turns)."""
    shape, group, order = ZOO[name]
    index = list(ZOO).index(name)
    fmt = MESH_FORMATS[index % len(MESH_FORMATS)]
    q, d = shapes.random_motion(index, shift=20.0)
    moved = shapes.moved(shape, q, d)
    report = pimech.analyze(write_mesh(*moved, tmp_path / name, fmt))
    check_group(report, group, order)
    check_bop_export(report, moved)


@pytest.mark.parametrize("fmt", MESH_FORMATS)
def test_one_shape_in_every_format(tmp_path, fmt):
    shape, group, order = ZOO["twisted_prism_d5"]
    q, d = shapes.random_motion(40, shift=20.0)
    moved = shapes.moved(shape, q, d)
    report = pimech.analyze(write_mesh(*moved, tmp_path / "d5", fmt))
    check_group(report, group, order)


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


def cylinder_with_knob(size_fraction, height=0.3):
    v, f = shapes.cylinder(0.5, 2.0)
    s = size_fraction * np.sqrt(1.0 + 4.0)
    return shapes.with_parts((v, f), shapes.block((s, s, s), (0.5 + s / 2 - 0.01 * s, 0, height)))


def test_small_details_do_not_break_symmetry():
    # A knob of 5 % of the diameter covers < 1 % of the surface: a detail.
    assert pimech.analyze(cylinder_with_knob(0.01)).symmetry.name == "D_inf"
    assert pimech.analyze(cylinder_with_knob(0.05)).symmetry.name == "D_inf"


def test_large_feature_breaks_symmetry():
    # A block a quarter of the diameter wide covers ~15 % of the surface and
    # moves the mean deviation past the limit: the part has no symmetry left.
    assert pimech.analyze(cylinder_with_knob(0.25)).symmetry.name == "C1"


def test_tolerance_options_change_the_decision():
    shape = cylinder_with_knob(0.25)
    assert not pimech.analyze(shape).symmetry.alternatives
    # Loose limits accept the block as a detail: a judgement call (17.8 % of
    # the surface), so D_inf is offered and the conservative group reported.
    loose = pimech.analyze(shape, tolerance=0.2, detail_area=0.3).symmetry
    offered = [a["group"] for a in loose.alternatives]
    assert loose.review and offered[-1] == "D_inf" and not any(g.startswith("C") and g[1:].isdigit()
                                                                  and int(g[1:]) > 2 for g in offered), offered
    assert can_contain("D_inf", loose.name) and loose.name != "D_inf"
    # Strict: no detail area at all, and the 5 % knob breaks the symmetry.
    assert pimech.analyze(cylinder_with_knob(0.05), detail_area=0.0).symmetry.name != "D_inf"


def test_report_axes_profiles_and_margins():
    report = pimech.analyze(shapes.prism(5))
    axes = report.to_dict()["symmetry"]["axes"]
    main = [a for a in axes if a["fold"] == 5]
    assert main and main[0]["type"] == "discrete" and main[0]["margin"] > 0.9
    prof = main[0]["profile"]
    angles = [round(a, 9) for a in prof["angles_deg"]]
    assert 72.0 in angles
    at72 = prof["chamfer"][angles.index(72.0)]
    assert at72 < 5e-3 * report.diameter and at72 < 0.05 * max(prof["chamfer"])
    assert prof["margin"][angles.index(72.0)] > 0 > min(prof["margin"])
    decided = {t["fold"]: t for t in main[0]["decisions"]}
    assert decided[5]["passed"] and decided[5]["outside"] == 0.0
    rule = report.to_dict()["symmetry"]["rule"]
    assert rule["distance"] == pytest.approx(0.02 * report.diameter)
    assert rule["detail_area"] == 0.15 and rule["mean_limit"] == pytest.approx(0.01 * report.diameter)


@pytest.mark.parametrize("name", ["prism_6", "prism_5", "pyramid_7", "box", "cube", "twisted_c7_chiral"])
@pytest.mark.parametrize("seed", [0, 1])
def test_frame_with_symmetry_is_equivariant(name, seed):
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
    # 14 points of a random polytope must not make every rotation look like a symmetry.
    v, _ = shapes.asymmetric()
    assert pimech.analyze(v).symmetry.name == "C1"


def isotropic_cylinder():
    # Surface inertia of a closed cylinder is isotropic at h ≈ 1.6697 r: the
    # axis is then no eigen-direction at all and must be found by search.
    from scipy.optimize import brentq

    def gap(h):
        side, cap = 2 * np.pi * h, np.pi
        return side + cap - (side * (0.5 + h * h / 12) + 2 * cap * (0.25 + h * h / 4))

    return shapes.cylinder(1.0, brentq(gap, 0.1, 5.0), sections=128)


@pytest.mark.parametrize("seed", range(8))
def test_cylinder_with_isotropic_inertia_is_d_inf(seed):
    """Built in memory and moved by 8 motions (the Newton step once raised LinAlgError here)."""
    q, d = shapes.random_motion(seed)
    moved = shapes.moved(isotropic_cylinder(), q, d)
    report = pimech.analyze(moved)
    assert report.frame.degeneracy == "isotropic"
    assert report.symmetry.name == "D_inf"
    check_bop_export(report, moved)


@pytest.mark.parametrize("name", ["cone", "pyramid_7"])
def test_noisy_cloud_frame_follows_the_refined_axis(name):
    """The symmetry axis found on a noisy cloud is a PA axis, not the noisy eigenvector."""
    q, d = shapes.random_motion(5)
    report = pimech.analyze(noisy_cloud(shapes.moved(ZOO[name][0], q, d)))
    main = [a for a in report.symmetry.axes if a.kind != "none" and (a.fold or 99) > 2]
    assert main
    axis = np.abs(main[0].axis)
    assert axis.max() > 1 - 1e-9
    for s in report.symmetry.discrete:  # group elements keep that axis fixed
        np.testing.assert_allclose(np.abs(s @ main[0].axis), axis, atol=1e-9)


# ----------------------------------------------------------------- real-like parts
REAL_LIKE = {
    "notched_cylinder": (shapes.notched_cylinder(), "D_inf"),
    "lettered_box": (shapes.lettered_box(), "D2"),
    "turned_twofold": (shapes.turned_twofold(), "C2"),
    "off_centre_axis": (shapes.off_centre_axis(), "D_inf"),
}


def soup(shape):
    """Every triangle with its own three corners, as STL stores it."""
    v, f = shape
    return v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)


@pytest.mark.parametrize("name", list(REAL_LIKE))
@pytest.mark.parametrize("form", ["welded", "soup", "stl", "obj"])
def test_real_like_parts(tmp_path, name, form):
    shape, group = REAL_LIKE[name]
    seed = list(REAL_LIKE).index(name) * 4 + ["welded", "soup", "stl", "obj"].index(form)
    q, d = shapes.random_motion(seed, shift=30.0)
    moved = shapes.moved(shape, q, d)
    source = {"welded": lambda: moved, "soup": lambda: soup(moved),
              "stl": lambda: write_mesh(*moved, tmp_path / name, "stl"),
              "obj": lambda: write_mesh(*soup(moved), tmp_path / name, "obj")}[form]()
    report = pimech.analyze(source)
    assert report.symmetry.name == group
    # Up to details: the exported symmetries hold by the rule's own standard.
    check_bop_export(report, moved, mean_limit=0.01, within=0.02, share=0.85)
    if form == "soup":
        assert report.normalization.welded_vertices > 0


def test_axis_found_away_from_the_principal_axes():
    shape = shapes.turned_twofold()
    base = pimech.analyze(shape, symmetry=False)
    report = pimech.analyze(shape)
    axis = report.rotation @ next(a.axis for a in report.symmetry.axes if a.kind == "discrete")
    np.testing.assert_allclose(np.abs(axis), [0, 0, 1], atol=1e-4)
    # The principal axes are ≥ 10° away from it; the PA frame is on the symmetry axis anyway.
    assert np.degrees(np.arccos(np.abs(base.rotation.T @ axis).max())) > 10
    assert np.abs(report.rotation.T @ axis).max() > 1 - 1e-9


def test_origin_is_the_fixed_point_when_the_axis_misses_the_centroid():
    q, d = shapes.random_motion(21, shift=40.0)
    report = pimech.analyze(shapes.moved(shapes.off_centre_axis(), q, d))
    origin = q.T @ (report.origin - d)  # back in the shape's own frame: the axis is z
    centroid = q.T @ (report.centroid - d)
    assert np.hypot(*centroid[:2]) > 0.005 * report.diameter  # the knob moved the centroid
    assert np.hypot(*origin[:2]) < 0.001 * report.diameter  # the origin is on the axis
    # Every group element is a rotation about the origin, so BOP offsets follow it.
    for m in report.to_dict()["bop"]["symmetries_discrete"]:
        t = np.array(m).reshape(4, 4)
        np.testing.assert_allclose(t[:3, :3] @ report.origin + t[:3, 3], report.origin, atol=1e-9)
    for c in report.to_dict()["bop"]["symmetries_continuous"]:
        np.testing.assert_allclose(c["offset"], report.origin)


def test_exact_subgroup_wins_over_an_approximate_larger_one():
    """A 12-gon passes every rotation up to its edges; its 12-fold rotations are exact."""
    assert pimech.analyze(shapes.prism(12)).symmetry.name == "D12"
    assert pimech.analyze(shapes.pyramid(12)).symmetry.name == "C12"
