"""Canonical labels: invariance, membership, idempotence, for every group type."""

import tempfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import pimech
from pimech._accel import LOADED_MIN_POSES, preload
from pimech.canonical import canonicalize
from pimech.rotations import axis_angle
from pimech.symmetry import group_order, name_of, standard_group
from tests.support import shapes

X, Y, Z = np.eye(3)
NAMES = ["C1", "C2", "D2", "C5", "D7", "C_inf", "D_inf", "SO3", "T", "O", "I"]
GROUPS = {name: standard_group(name) for name in NAMES}
# An oblique C5 too: canonical labels must not depend on the group's axes lying on the frame's.
_tilt = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
GROUPS["C5"] = ([_tilt @ s @ _tilt.T for s in GROUPS["C5"][0]], [])


@pytest.mark.parametrize("name", NAMES)
def test_group_orders(name):
    discrete, axes = GROUPS[name]
    assert name_of(discrete, axes) == name
    order = group_order(name)
    if order is None:  # continuous: one axis (C_inf, D_inf) or three (SO3), finite part of 1 or 2
        assert len(axes) == (3 if name == "SO3" else 1)
        assert len(discrete) == (2 if name == "D_inf" else 1)
    else:
        assert len(discrete) == order and not axes
    # Closed under products and inverses, identity first.
    np.testing.assert_allclose(discrete[0], np.eye(3), atol=1e-12)
    for a in discrete:
        for b in discrete:
            assert min(np.abs(a @ b - c).max() for c in discrete) < 1e-9


def group_samples(name, rng, count=6):
    discrete, axes = GROUPS[name]
    if len(axes) >= 2:
        return Rotation.random(count, random_state=rng).as_matrix()
    if not axes:
        return np.array(discrete)
    theta = rng.uniform(0, 2 * np.pi, count)
    return np.array([d @ axis_angle(axes[0], t) for d in discrete for t in theta])


def in_group(name, m):
    """Is each (n, 3, 3) rotation an element of the group?"""
    discrete, axes = GROUPS[name]
    if len(axes) >= 2:
        return np.ones(len(m), bool)
    if not axes:
        return np.array([min(np.abs(x - s).max() for s in discrete) < 1e-9 for x in m])
    a = axes[0]
    ok = []
    for x in m:
        # x = d R(a, θ): then dᵀ x fixes a.
        ok.append(any(np.abs(d.T @ x @ a - a).max() < 1e-9 for d in discrete))
    return np.array(ok)


@pytest.mark.parametrize("name", list(GROUPS))
@pytest.mark.parametrize("seed", range(3))
def test_invariance_membership_idempotence(name, seed):
    rng = np.random.default_rng(seed)
    discrete, axes = GROUPS[name]
    r = Rotation.random(300, random_state=rng).as_matrix()
    c = canonicalize(r, discrete, axes).rotation
    # Membership: the canonical label is the same pose up to a group element.
    assert in_group(name, np.swapaxes(r, 1, 2) @ c).all()
    # Idempotence.
    np.testing.assert_allclose(canonicalize(c, discrete, axes).rotation, c, atol=1e-9)
    # Invariance: every equivalent label has the same canonical label.
    for s in group_samples(name, rng):
        np.testing.assert_allclose(canonicalize(r @ s, discrete, axes).rotation, c, atol=1e-8)


@pytest.mark.parametrize("name", ["D7", "O", "D_inf"])
def test_reference_rotation(name):
    rng = np.random.default_rng(4)
    discrete, axes = GROUPS[name]
    ref = Rotation.random(random_state=rng).as_matrix()
    r = Rotation.random(200, random_state=rng).as_matrix()
    c = canonicalize(r, discrete, axes, reference=ref).rotation
    # No equivalent pose is closer to the reference than the canonical one.
    for s in group_samples(name, rng, count=40):
        assert np.all(np.trace(ref.T @ (r @ s), axis1=1, axis2=2)
                      <= np.trace(ref.T @ c, axis1=1, axis2=2) + 1e-9)


def test_applied_symmetry_is_reported():
    discrete, axes = GROUPS["D_inf"]
    r = Rotation.random(50, random_state=np.random.default_rng(5)).as_matrix()
    res = canonicalize(r, discrete, axes)
    s = np.array(discrete)[res.index] @ np.stack([axis_angle(Z, t) for t in res.angle])
    np.testing.assert_allclose(r @ s, res.rotation, atol=1e-12)


@pytest.mark.parametrize("shape, group", [(shapes.prism(6), "D6"), (shapes.cone(), "C_inf"),
                                          (shapes.cube(), "O")])
def test_canonical_label_is_the_same_physical_pose(shape, group):
    v, f = shape
    v = v * 30 + [200.0, -50.0, 400.0]  # model origin far from the centroid
    report = pimech.analyze((v, f))
    assert report.symmetry.name == group
    rng = np.random.default_rng(6)
    r = Rotation.random(20, random_state=rng).as_matrix()
    t = rng.normal(size=(20, 3)) * 300
    r_c, t_c, extra = report.canonicalize_labels(r, t)
    assert len(extra) == 20 and {"sym_index", "sym_angle_deg"} <= set(extra[0])
    x_pa = report.model_to_principal_points(v)
    for i in range(20):
        seen = v @ r[i].T + t[i]
        canon = x_pa @ r_c[i].T + t_c[i]
        # The same surface in the camera: vertices land on vertices (or, for
        # the cone, on the same circles, checked with a generous bound).
        bound = (1e-6 if group != "C_inf" else 0.01) * report.diameter
        assert cKDTree(seen).query(canon)[0].max() < bound
    # Model-frame output, then back through the PA frame: the same canonical label.
    r_m, t_m, _ = report.canonicalize_labels(r, t, frame="model")
    r_pa2, t_pa2 = report.to_principal(r_m, t_m)
    np.testing.assert_allclose(report.canonicalize(r_pa2), r_c, atol=1e-8)
    np.testing.assert_allclose(t_pa2, t_c, atol=1e-7)


def test_canonicalize_needs_symmetry():
    report = pimech.analyze(shapes.box(), symmetry=False)
    with pytest.raises(pimech.OptionError, match="without symmetry"):
        report.canonicalize(np.eye(3))


@pytest.mark.parametrize("name", list(GROUPS))
def test_compiled_kernel_matches_numpy_path(name, monkeypatch):
    from pimech import _kernels

    if not _kernels.AVAILABLE:
        pytest.skip("numba not installed")
    discrete, axes = GROUPS[name]
    preload()
    rng = np.random.default_rng(9)
    r = Rotation.random(LOADED_MIN_POSES + 4096, random_state=rng).as_matrix()
    ref = Rotation.random(random_state=rng).as_matrix()
    for reference in (None, ref):
        fast = canonicalize(r, discrete, axes, reference)
        monkeypatch.setattr(_kernels, "AVAILABLE", False)
        slow = canonicalize(r, discrete, axes, reference)
        monkeypatch.setattr(_kernels, "AVAILABLE", True)
        np.testing.assert_allclose(fast.rotation, slow.rotation, atol=1e-12)
        np.testing.assert_array_equal(fast.index, slow.index)
        np.testing.assert_allclose(fast.angle, slow.angle, atol=1e-12)


def test_compiled_kernel_rejects_bad_rotations():
    preload()
    r = Rotation.random(4101, random_state=np.random.default_rng(1)).as_matrix()
    r[4000, 0, 0] = np.nan
    with pytest.raises(pimech.PoseError, match=r"poses\[4000\]: rotation has a non-finite"):
        canonicalize(r, *GROUPS["D7"])
    r[4000] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(pimech.PoseError, match="determinant"):
        canonicalize(r, *GROUPS["C_inf"])


from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

unit_quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(q=unit_quaternions, name=st.sampled_from(sorted(GROUPS)), pick=st.integers(0, 10_000),
       theta=st.floats(0, 2 * np.pi))
def test_invariance_property(q, name, pick, theta):
    """Hypothesis: any rotation, any group element (any angle for continuous parts)."""
    discrete, axes = GROUPS[name]
    r = Rotation.from_quat(np.asarray(q) / np.linalg.norm(q)).as_matrix()[None]
    s = discrete[pick % len(discrete)]
    if len(axes) == 1:
        s = s @ axis_angle(axes[0], theta)
    elif len(axes) >= 2:
        s = Rotation.from_rotvec(np.asarray(q[:3]) * theta).as_matrix()
    c = canonicalize(r, discrete, axes).rotation
    # Hypothesis likes exact ties (a measure-zero set where the label jumps, see
    # the README); keep to inputs where 1e-3 rad nudges move the label by as
    # little (near a tie the scores differ only to second order).
    nudges = Rotation.from_rotvec(np.concatenate([np.eye(3), -np.eye(3)]) * 1e-3).as_matrix()
    for nudge in nudges:
        assume(np.abs(canonicalize(r @ nudge, discrete, axes).rotation - c).max() < 1e-2)
    c2 = canonicalize(r @ s, discrete, axes).rotation
    np.testing.assert_allclose(c2, c, atol=1e-7)
    np.testing.assert_allclose(canonicalize(c, discrete, axes).rotation, c, atol=1e-9)
    assert in_group(name, np.swapaxes(r, 1, 2) @ c).all()


def test_numba_caches_in_a_private_temporary_folder_when_no_default_is_writable(monkeypatch, tmp_path):
    """A read-only install and an unwritable HOME: numba's two defaults fail, a temporary folder works."""
    from pimech import _kernels

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home" / ".cache"))
    assert _kernels._cache_dir() is None  # the install here is writable
    assert _kernels._writable(tmp_path / "not" / "yet" / "made")
    monkeypatch.setattr(_kernels, "_writable", lambda folder: False)
    fallback = _kernels._cache_dir()
    assert fallback is not None and Path(fallback).parent == Path(tempfile.gettempdir())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "chosen"))
    assert _kernels._cache_dir() is None  # the user's choice stands


@pytest.mark.parametrize("name", ["D30", "D12", "D6", "I", "O", "T"])
def test_each_family_names_its_standard_group(name):
    """The naming rule tells a dihedral group from a polyhedral one of the same order
    (D30 and I have 60 elements; D30 was named I once)."""
    discrete, axes = standard_group(name)
    assert len(discrete) == group_order(name) and name_of(discrete, axes) == name


@pytest.mark.parametrize("name", ["C2", "C5", "C7", "D2", "D3", "D6", "D30", "T", "O", "I"])
def test_each_standard_group_is_scipys_own(name):
    """scipy's ``Rotation.create_group`` (main axis z) as the oracle: the same rotations, every
    one (pimech closes T, O and I from two generators of its own)."""
    ours = np.array(standard_group(name)[0])
    theirs = Rotation.create_group(name, axis="Z").as_matrix()
    apart = np.abs(ours[:, None] - theirs[None]).max(axis=(2, 3))
    assert len(ours) == len(theirs)
    assert (apart.min(axis=1) < 1e-9).all() and (apart.min(axis=0) < 1e-9).all()
