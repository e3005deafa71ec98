"""Pose conversion: round trips, the camera-frame identity, validation."""

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pimech
from pimech import _kernels
from tests.support import shapes


@pytest.fixture(scope="module")
def report_and_points():
    v, f = shapes.asymmetric()
    v = v * 40 + [300.0, -120.0, 800.0]  # origin far from the centroid, mm-like
    return pimech.analyze((v, f), symmetry=False), v


def random_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return Rotation.random(n, random_state=rng).as_matrix(), rng.normal(size=(n, 3)) * 500


def test_round_trip(report_and_points):
    report, _ = report_and_points
    r, t = random_poses(1000)
    r_pa, t_pa = report.to_principal(r, t)
    r2, t2 = report.to_original(r_pa, t_pa)
    np.testing.assert_allclose(r2, r, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-12 * 1000)


def test_camera_points_are_unchanged(report_and_points):
    report, v = report_and_points
    r, t = random_poses(50, seed=1)
    r_pa, t_pa = report.to_principal(r, t)
    x_pa = report.model_to_principal_points(v)
    cam_model = np.einsum("nij,vj->nvi", r, v) + t[:, None, :]
    cam_pa = np.einsum("nij,vj->nvi", r_pa, x_pa) + t_pa[:, None, :]
    np.testing.assert_allclose(cam_pa, cam_model, atol=1e-9)
    assert np.abs(t_pa - t).max() > 1.0  # the translation does change


def test_single_pose_and_batch_shapes(report_and_points):
    report, _ = report_and_points
    r, t = random_poses(24, seed=2)
    r_pa, t_pa = report.to_principal(r[0], t[0])
    assert r_pa.shape == (3, 3) and t_pa.shape == (3,)
    r_b, _t_b = report.to_principal(r.reshape(4, 6, 3, 3), t.reshape(4, 6, 3))
    assert r_b.shape == (4, 6, 3, 3)
    np.testing.assert_allclose(r_b.reshape(24, 3, 3)[0], r_pa)
    r_flat, _ = report.to_principal(r.reshape(24, 9), t)
    np.testing.assert_allclose(r_flat, r_b.reshape(24, 3, 3))


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda r: r * 1.01, "not orthonormal"),
        (lambda r: r @ np.diag([1.0, 1.0, -1.0]), "determinant"),
        (lambda r: np.where(np.eye(3, dtype=bool), np.nan, r), "non-finite"),
    ],
)
def test_bad_rotation_names_its_index(report_and_points, mutate, message):
    report, _ = report_and_points
    r, t = random_poses(10, seed=3)
    r[7] = mutate(r[7])
    with pytest.raises(pimech.PoseError, match=message) as info:
        report.to_principal(r, t)
    assert info.value.index == 7 and "poses[7]" in str(info.value)


def test_bad_shapes(report_and_points):
    report, _ = report_and_points
    r, t = random_poses(3)
    with pytest.raises(pimech.PoseError, match="translations have shape"):
        report.to_principal(r, t[:2])
    with pytest.raises(pimech.PoseError, match="rotations have shape"):
        report.to_principal(np.zeros((3, 4)), t)
    t[1, 0] = np.inf
    with pytest.raises(pimech.PoseError, match=r"poses\[1\]: translation"):
        report.to_original(r, t)


@pytest.mark.parametrize("inverse", [False, True])
def test_the_compiled_frame_change_equals_numpy_and_names_the_same_bad_pose(report_and_points, monkeypatch,
                                                                           inverse):
    from pimech import _accel, _kernels, poses

    if not _kernels.AVAILABLE:
        pytest.skip("numba not installed")
    _accel.preload()
    report, _ = report_and_points
    n = 4103  # past the bad poses below, and past the size that runs compiled once loaded
    r, t = random_poses(n, seed=5)
    change = poses.to_original if inverse else poses.to_principal
    fast = change(r.reshape(n, 9), t, report.rotation, report.origin)
    monkeypatch.setattr(_kernels, "AVAILABLE", False)
    slow = change(r, t, report.rotation, report.origin)
    for bad_at, make_bad, message in ((4100, lambda a, b: a.__setitem__((4100, 1, 1), np.inf), "non-finite"),
                                      (17, lambda a, b: a.__setitem__(17, np.diag([1.0, 1, -1])), "determinant"),
                                      (900, lambda a, b: b.__setitem__((900, 2), np.nan), "translation")):
        rb, tb = r.copy(), t.copy()
        make_bad(rb, tb)
        for available in (False, True):
            monkeypatch.setattr(_kernels, "AVAILABLE", available)
            with pytest.raises(pimech.PoseError, match=rf"poses\[{bad_at}\]: .*{message}"):
                change(rb, tb, report.rotation, report.origin)
    monkeypatch.setattr(_kernels, "AVAILABLE", True)
    np.testing.assert_allclose(fast[0], slow[0], atol=1e-14)
    np.testing.assert_allclose(fast[1], slow[1], atol=1e-9)
    far, rf = t.copy(), r.copy()
    # |R c| stays under √3·1e308 < 1.797e308 for every pose; only pose 3000 adds its t to it, past the range.
    far[3000], rf[3000] = -1e308 if inverse else 1e308, np.eye(3)
    for available in (False, True):
        monkeypatch.setattr(_kernels, "AVAILABLE", available)
        with pytest.raises(pimech.PoseError, match=r"poses\[3000\]: the converted pose is not finite"):
            pimech.labels._finite(pimech.labels.Converted(*change(rf, far, np.eye(3), np.full(3, 1e308))))


def test_the_kernels_load_once_the_process_has_converted_enough_poses_in_all():
    """A short run never pays numba's load for less than it saves; batches of any size add up."""
    probe = (
        "import sys\n"
        "import numpy as np\n"
        "from pimech import _accel, poses\n"
        "r, t = np.tile(np.eye(3), (10_000, 1, 1)), np.zeros((10_000, 3))\n"
        "for _ in range(10):\n"
        "    poses.to_principal(r, t, np.eye(3), np.zeros(3))\n"
        "print('numba' in sys.modules)\n"
        "_accel.COMPILED_MIN_POSES = 250_000\n"
        "for _ in range(15):\n"
        "    poses.to_principal(r, t, np.eye(3), np.zeros(3))\n"
        "    print('numba' in sys.modules)\n"
        "print(_accel.kernels(_accel.LOADED_MIN_POSES) is not None, _accel.kernels(_accel.LOADED_MIN_POSES - 1))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0] == "False"  # 100k poses: numpy all along
    # 100k before, then 10k per batch: the 15th batch reaches 250k and loads the kernels.
    assert lines[1:16] == ["False"] * 14 + ["True"]
    assert lines[16] == ("True None" if _kernels.AVAILABLE else "False None")
