"""Mass models against closed forms and the paper's formula."""

import numpy as np
import pytest

import pimech
from pimech.mass import mass_properties
from tests.support import shapes


def box_solid_moments(a, b, c):
    m = a * b * c
    return np.sort([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])


def box_shell_moments(a, b, c):
    """Thin shell of unit density: sum of the six face plates (parallel-axis)."""

    def about_x(a, b, c):  # moment about the axis of length a
        # two faces ⊥ x (b×c plates at x=±a/2): plate moment about x-parallel axis
        fx = 2 * (b * c) * (b * b + c * c) / 12
        # two faces ⊥ y (a×c plates at y=±b/2)
        fy = 2 * (a * c) * (c * c / 12 + (b / 2) ** 2)
        # two faces ⊥ z (a×b plates at z=±c/2)
        fz = 2 * (a * b) * (b * b / 12 + (c / 2) ** 2)
        return fx + fy + fz

    return np.sort([about_x(a, b, c), about_x(b, a, c), about_x(c, b, a)])


@pytest.mark.parametrize("dims", [(1, 2, 3), (0.3, 5, 1.1), (2, 2, 2)])
def test_solid_box_moments(dims):
    report = pimech.analyze(shapes.box(*dims), inertia="volume", symmetry=False)
    np.testing.assert_allclose(report.frame.moments, box_solid_moments(*dims), rtol=1e-12)
    assert report.mass == pytest.approx(np.prod(dims), rel=1e-12)


@pytest.mark.parametrize("dims", [(1, 2, 3), (0.3, 5, 1.1)])
def test_box_shell_moments(dims):
    report = pimech.analyze(shapes.box(*dims), inertia="surface", symmetry=False)
    np.testing.assert_allclose(report.frame.moments, box_shell_moments(*dims), rtol=1e-12)


def test_vertex_mode_is_the_papers_formula():
    # Four hand-picked points; the paper: c = mean, I = Σ (|v−c|² I − (v−c)(v−c)ᵀ).
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 4, 0], [0, 0, 6]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    g = pimech.load((v, faces))
    mp = mass_properties(g, "vertices")
    np.testing.assert_allclose(mp.centroid, [0.5, 1.0, 1.5])
    # By hand: r = v − c; Σ r rᵀ has diagonal (3, 12, 27) and off-diagonals
    # Σ x y = (−.5)(−1)·3 + (1.5)(−1) + (−.5)(3) = 1.5 − 1.5 − 1.5 = −1.5, etc.
    expected = np.array([[39.0, 2.0, 3.0], [2.0, 30.0, 6.0], [3.0, 6.0, 15.0]])
    np.testing.assert_allclose(mp.tensor, expected, atol=1e-12)
    assert mp.mass == 4


def test_tessellation_independence_of_surface_mode():
    plain = shapes.box(1, 2, 3)
    refined = shapes.subdivide_one_face(plain, 20)
    surf_a = pimech.analyze(plain, symmetry=False)
    surf_b = pimech.analyze(refined, symmetry=False)
    np.testing.assert_allclose(surf_b.centroid, surf_a.centroid, atol=1e-12)
    np.testing.assert_allclose(surf_b.frame.moments, surf_a.frame.moments, rtol=1e-12)
    # The paper's vertex masses follow the new vertices: the centroid moves
    # towards the subdivided face by far more than round-off.
    vert_a = pimech.analyze(plain, inertia="vertices", symmetry=False)
    vert_b = pimech.analyze(refined, inertia="vertices", symmetry=False)
    assert np.linalg.norm(vert_b.centroid - vert_a.centroid) > 0.1
    vol_b = pimech.analyze(refined, inertia="volume", symmetry=False)
    np.testing.assert_allclose(vol_b.frame.moments, box_solid_moments(1, 2, 3), rtol=1e-12)


def test_volume_model_refuses_open_mesh():
    v, f = shapes.box()
    with pytest.raises(pimech.GeometryError, match="closed, consistently oriented"):
        pimech.analyze((v, f[1:]), inertia="volume", symmetry=False)


def test_volume_model_accepts_inward_faces():
    v, f = shapes.box(1, 2, 3)
    report = pimech.analyze((v, f[:, ::-1]), inertia="volume", symmetry=False)
    np.testing.assert_allclose(report.frame.moments, box_solid_moments(1, 2, 3), rtol=1e-12)


def test_point_cloud_uses_point_masses():
    pts = np.random.default_rng(0).normal(size=(500, 3)) * [1, 2, 3]
    report = pimech.analyze(pts, symmetry=False)
    assert report.inertia == "points" and report.kind == "point_cloud"
    c = pts.mean(axis=0)
    r = pts - c
    expected = np.trace(r.T @ r) * np.eye(3) - r.T @ r
    np.testing.assert_allclose(report.frame.moments, np.linalg.eigvalsh(expected), rtol=1e-10)


def test_far_origin_keeps_precision():
    v, f = shapes.box(1, 2, 3)
    report = pimech.analyze((v + 1e6, f), symmetry=False)
    np.testing.assert_allclose(report.frame.moments, box_shell_moments(1, 2, 3), rtol=1e-8)
    np.testing.assert_allclose(report.centroid, [1e6] * 3, rtol=0, atol=1e-8)
