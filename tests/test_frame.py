"""The PA frame: conventions and equivariance under random rigid motions."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import pimech
from tests.support import shapes

MOTIONS = range(8)


def pa_points(shape, **kw):
    report = pimech.analyze(shape, symmetry=False, **kw)
    return report, report.model_to_principal_points(shape[0])


def set_distance(a, b):
    """Symmetric max nearest-neighbour distance between two point sets."""
    return max(cKDTree(a).query(b)[0].max(), cKDTree(b).query(a)[0].max())


@pytest.mark.parametrize("seed", MOTIONS)
def test_asymmetric_frame_is_equivariant(seed):
    shape = shapes.asymmetric()
    base = pimech.analyze(shape, symmetry=False)
    q, d = shapes.random_motion(seed)
    moved = pimech.analyze(shapes.moved(shape, q, d), symmetry=False)
    np.testing.assert_allclose(moved.rotation, q @ base.rotation, atol=1e-9)
    np.testing.assert_allclose(moved.centroid, q @ base.centroid + d, atol=1e-9)
    np.testing.assert_allclose(moved.frame.moments, base.frame.moments, rtol=1e-10)


SYMMETRIC = {
    "box": shapes.box(1, 2, 3),
    "square_prism": shapes.prism(4),
    "hexagonal_prism": shapes.prism(6),
    "pentagonal_pyramid": shapes.pyramid(5),
    "c2_shape": shapes.c2_shape(),
    "c7_chiral": shapes.cyclic(7),
    "cube": shapes.cube(),
    "tetrahedron": shapes.tetrahedron(),
    "icosahedron": shapes.icosahedron(),
}


@pytest.mark.parametrize("name", list(SYMMETRIC))
@pytest.mark.parametrize("seed", MOTIONS)
def test_symmetric_frame_is_equivariant_up_to_symmetry(name, seed):
    """A moved copy has the same PA-frame vertex set (the tessellations used
    are symmetric, so an element of the group maps the vertex set onto itself)."""
    shape = SYMMETRIC[name]
    base, x = pa_points(shape)
    q, d = shapes.random_motion(seed)
    moved_shape = shapes.moved(shape, q, d)
    _, y = pa_points(moved_shape)
    assert set_distance(x, y) < 1e-8 * base.diameter


@pytest.mark.parametrize("seed", MOTIONS)
def test_cylinder_frame_is_equivariant_up_to_its_continuous_symmetry(seed):
    shape = shapes.cylinder(0.5, 2.0)
    base, x = pa_points(shape)
    q, d = shapes.random_motion(seed)
    moved, y = pa_points(shapes.moved(shape, q, d))
    assert base.frame.unique_axis == moved.frame.unique_axis == 0  # long: smallest moment
    # Up to rotation about the axis and the end-for-end flip: compare (ρ, |z|).
    def profile(p):
        return np.column_stack([np.linalg.norm(p[:, 1:], axis=1), np.abs(p[:, 0])])

    assert set_distance(profile(x), profile(y)) < 1e-9


@pytest.mark.parametrize("name", ["box", "square_prism", "c7_chiral", "cube"])
def test_frame_conventions(name):
    shape = SYMMETRIC[name]
    report = pimech.analyze(shape, symmetry=False)
    v = report.rotation
    np.testing.assert_allclose(v.T @ v, np.eye(3), atol=1e-12)
    assert np.linalg.det(v) == pytest.approx(1.0)
    assert np.all(np.diff(report.frame.moments) >= 0)
    # The inertia tensor is diagonal in the PA frame, with the moments in order.
    from pimech.mass import mass_properties

    mp = mass_properties(pimech.load(shape))
    diag = v.T @ mp.tensor @ v
    np.testing.assert_allclose(diag, np.diag(report.frame.moments), atol=1e-10 * mp.tensor.max())


def test_degeneracy_is_reported():
    assert pimech.analyze(shapes.box(), symmetry=False).frame.degeneracy == "none"
    flat = pimech.analyze(shapes.prism(6, h=0.3), symmetry=False)
    assert flat.frame.degeneracy == "axial" and flat.frame.unique_axis == 2
    assert flat.frame.eigen_gaps[0] < 1e-12
    assert pimech.analyze(shapes.cube(), symmetry=False).frame.degeneracy == "isotropic"


def test_noisy_point_cloud_frame_is_equivariant():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(3000, 3)) * [1.0, 2.0, 4.0]
    base = pimech.analyze(pts, symmetry=False)
    q, d = shapes.random_motion(11)
    moved = pimech.analyze(pts @ q.T + d, symmetry=False)
    np.testing.assert_allclose(moved.rotation, q @ base.rotation, atol=1e-9)
