"""Metrics against brute-force references written independently here."""

import dataclasses

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

import pimech
from pimech import metrics
from pimech.metrics import Symmetries
from tests.support import shapes

RNG = np.random.default_rng(0)


def poses(n, seed):
    rng = np.random.default_rng(seed)
    return Rotation.random(n, random_state=rng).as_matrix(), rng.normal(size=(n, 3)) * 20 + [0, 0, 500]


def brute_transforms(sym: Symmetries, steps=3600):
    """Every symmetry as a 4x4, continuous ones densely sampled."""
    if not sym.continuous:
        return list(sym.discrete)
    a, o = sym.continuous[0]
    rs = Rotation.from_rotvec(np.outer(np.linspace(0, 2 * np.pi, steps, endpoint=False), a)).as_matrix()
    about = np.tile(np.eye(4), (steps, 1, 1))
    about[:, :3, :3], about[:, :3, 3] = rs, o - rs @ o
    return [m for d in sym.discrete for m in d @ about]


def test_adi_direction_matters():
    """On a lopsided point set the two directions differ; ADD-S is the ground-truth one."""
    pts = np.concatenate([RNG.normal(size=(300, 3)), RNG.normal(size=(20, 3)) * 0.1 + [8, 0, 0]])
    r = Rotation.from_rotvec([0, 0, 0.4]).as_matrix()[None]
    t = np.array([[1.0, 0.0, 0.0]])
    e, g = pts @ r[0].T + t[0], pts
    dist = np.sqrt(((e[:, None] - g[None]) ** 2).sum(-1))
    from_gt, from_est = dist.min(axis=0).mean(), dist.min(axis=1).mean()
    assert abs(from_gt - from_est) > 1e-3  # far above round-off: the directions are distinct
    assert metrics.adi(r, t, np.eye(3)[None], np.zeros((1, 3)), pts)[0] == pytest.approx(from_gt)


def test_re_te_add_against_loops():
    re_, te_ = poses(30, 1)
    rg, tg = poses(30, 2)
    pts = RNG.normal(size=(200, 3)) * 30
    for i in range(30):
        ang = np.degrees(Rotation.from_matrix(re_[i] @ rg[i].T).magnitude())
        assert metrics.re(re_, rg)[i] == pytest.approx(ang, abs=1e-6)
        e, g = pts @ re_[i].T + te_[i], pts @ rg[i].T + tg[i]
        assert metrics.add(re_, te_, rg, tg, pts)[i] == pytest.approx(np.linalg.norm(e - g, axis=1).mean())
        dist = np.sqrt(((e[:, None] - g[None]) ** 2).sum(-1))  # (estimated, ground truth)
        # BOP's pose_error.adi: for every ground-truth point, its nearest estimated point.
        assert metrics.adi(re_, te_, rg, tg, pts)[i] == pytest.approx(dist.min(axis=0).mean())
    np.testing.assert_allclose(metrics.te(te_, tg), np.linalg.norm(te_ - tg, axis=1))


@pytest.fixture(scope="module", params=["D6", "D_inf", "C_inf", "O"])
def symmetric_model(request):
    shape = {"D6": shapes.prism(6), "D_inf": shapes.cylinder(), "C_inf": shapes.cone(),
             "O": shapes.cube()}[request.param]
    v, f = shape
    v = v * 40 + [10.0, -5.0, 3.0]
    report = pimech.analyze((v, f))
    assert report.symmetry.name == request.param
    return report, v[:: max(1, len(v) // 150)]


def test_mssd_and_re_sym_against_brute_force(symmetric_model):
    report, pts = symmetric_model
    sym = Symmetries.from_report(report)
    rg, tg = poses(12, 3)
    # Estimates near an equivalent pose, plus noise: the interesting regime.
    s_all = brute_transforms(sym, steps=720)
    picks = [s_all[i] for i in RNG.integers(0, len(s_all), 12)]
    noise = Rotation.from_rotvec(RNG.normal(size=(12, 3)) * 0.05).as_matrix()
    re_ = np.array([rg[i] @ picks[i][:3, :3] for i in range(12)]) @ noise
    te_ = tg + RNG.normal(size=(12, 3))
    got = metrics.mssd(re_, te_, rg, tg, pts, sym)
    got_re = metrics.re_sym(re_, rg, sym)
    dense = brute_transforms(sym)
    dense_r = np.array(dense)[:, :3, :3]
    for i in range(12):
        e = pts @ re_[i].T + te_[i]
        ref = min(np.linalg.norm(e - ((pts @ s[:3, :3].T + s[:3, 3]) @ rg[i].T + tg[i]), axis=1).max()
                  for s in dense)
        # Dense sampling can only be above the exact minimum, by at most the
        # distance a point moves in half a sampling step.
        step = 2 * np.pi / 3600 if sym.continuous else 0.0
        bound = np.linalg.norm(pts - pts.mean(axis=0), axis=1).max() * 2 * step / 2 + 1e-9
        assert ref - bound <= got[i] <= ref + 1e-9
        ref_re = float(np.degrees(Rotation.from_matrix(re_[i].T @ rg[i] @ dense_r).magnitude()).min())
        assert got_re[i] <= ref_re + 1e-7 and got_re[i] == pytest.approx(ref_re, abs=0.06)


def test_mspd_against_brute_force():
    v, f = shapes.cylinder()
    report = pimech.analyze((v * 40, f))
    sym = Symmetries.from_report(report)
    pts = (v * 40)[::4]
    k = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    rg, tg = poses(6, 5)
    re_, te_ = rg @ Rotation.from_rotvec(RNG.normal(size=(6, 3)) * 0.1).as_matrix(), tg + 2.0
    got = metrics.mspd(re_, te_, rg, tg, k, pts, sym)

    def proj(x):
        u = x @ k.T
        return u[:, :2] / u[:, 2:]

    dense = brute_transforms(sym)
    for i in range(6):
        e = proj(pts @ re_[i].T + te_[i])
        ref = min(np.linalg.norm(e - proj((pts @ s[:3, :3].T + s[:3, 3]) @ rg[i].T + tg[i]), axis=1).max()
                  for s in dense)
        # Dense 0.1° sampling overshoots a kinked minimum by at most ~0.05 px here.
        assert got[i] <= ref + 1e-9 and got[i] == pytest.approx(ref, abs=0.05)


def test_sphere_mssd_is_centre_distance():
    report = pimech.analyze(shapes.sphere(3))
    sym = Symmetries.from_report(report)
    assert sym.full
    rg, tg = poses(5, 7)
    re_, _ = poses(5, 8)
    got = metrics.mssd(re_, tg + [3.0, 0, 4.0], rg, tg, shapes.sphere(3)[0], sym)
    np.testing.assert_allclose(got, 5.0, atol=1e-6)
    np.testing.assert_allclose(metrics.re_sym(re_, rg, sym), 0.0)


def test_recalls():
    err = np.array([0.0, 1.0, 2.0, 3.0, 10.0])
    np.testing.assert_allclose(metrics.recall(err, [1.0, 2.5, 100]), [0.2, 0.6, 1.0])
    assert metrics.add_s_accuracy(err, diameter=25.0) == pytest.approx(0.6)
    assert metrics.mssd_recall([0.0] * 3, 10.0) == 1.0
    assert metrics.mspd_recall([7.0], 640) == pytest.approx(0.9)


def test_metrics_validate_rotations():
    with pytest.raises(pimech.PoseError, match="estimates"):
        metrics.re(np.ones((2, 3, 3)), np.eye(3)[None].repeat(2, 0))


def test_bop_entries_are_validated_as_given_symmetries():
    from pimech.errors import OptionError

    zero_axis = {"symmetries_continuous": [{"axis": [0, 0, 0], "offset": [0, 0, 0]}]}
    mirror = {"symmetries_discrete": [[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}
    for entry, message in ((zero_axis, "non-zero axis"), (mirror, "not a proper rotation"),
                           ({"symmetries_discret": []}, "did you mean")):
        with pytest.raises(OptionError, match=message):
            metrics.Symmetries.from_bop(entry)
    sym = metrics.Symmetries.from_bop({"diameter": 3.0, "symmetries_continuous": [{"axis": [0, 0, 2],
                                                                                  "offset": [1, 0, 0]}]})
    np.testing.assert_allclose(sym.continuous[0][0], [0, 0, 1])


@pytest.mark.parametrize("error", ["mssd", "mspd"])
def test_cutting_planes_give_the_search_over_every_point(error, monkeypatch):
    # A dense cylinder (3000 points, far more than the 26 extreme ones the search starts
    # from): the minimum over a subset is checked against every point, so it must equal the
    # search that evaluates every point at every angle.
    solid = trimesh.creation.cylinder(radius=40, height=120, sections=64)
    pts = np.vstack([solid.vertices, trimesh.sample.sample_surface(solid, 3000, seed=4)[0]]) + [3.0, -2.0, 1.0]
    sym = Symmetries(continuous=((np.array([0.0, 0.0, 1.0]), np.array([3.0, -2.0, 1.0])),))
    rg, tg = poses(40, 7)
    tg[:, 2] += 300
    re_ = rg @ Rotation.from_rotvec(RNG.normal(size=(40, 3)) * 0.15).as_matrix()
    te_ = tg + RNG.normal(size=(40, 3)) * 4
    k = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])

    def run():
        return (metrics.mssd(re_, te_, rg, tg, pts, sym) if error == "mssd"
                else metrics.mspd(re_, te_, rg, tg, k, pts, sym))

    cut = run()
    monkeypatch.setattr(metrics, "thresholds", dataclasses.replace(metrics.thresholds, cutting_rounds=0))
    every = run()
    np.testing.assert_allclose(cut, every, rtol=1e-9, atol=1e-9)


def test_batches_of_poses_give_the_errors_of_one_batch(monkeypatch):
    # Memory is bounded by splitting the poses: each batch must give the same bits, with one
    # camera for all or one per pose.
    v, _ = shapes.cylinder()
    pts = v * 30
    sym = Symmetries(continuous=((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
    rg, tg = poses(30, 9)
    re_ = rg @ Rotation.from_rotvec(RNG.normal(size=(30, 3)) * 0.1).as_matrix()
    te_ = tg + 3.0
    k = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    cameras = np.broadcast_to(k, (30, 3, 3)) * np.linspace(0.9, 1.1, 30)[:, None, None]
    cameras[:, 2] = [0, 0, 1]
    whole = (metrics.mssd(re_, te_, rg, tg, pts, sym), metrics.mspd(re_, te_, rg, tg, k, pts, sym),
             metrics.mspd(re_, te_, rg, tg, cameras, pts, sym))
    monkeypatch.setattr(metrics, "SYMMETRIC_CHUNK", 7 * len(pts))  # batches of 7 poses
    batched = (metrics.mssd(re_, te_, rg, tg, pts, sym), metrics.mspd(re_, te_, rg, tg, k, pts, sym),
               metrics.mspd(re_, te_, rg, tg, cameras, pts, sym))
    for one, many in zip(whole, batched, strict=True):
        np.testing.assert_array_equal(many, one)
    assert not np.allclose(whole[1], whole[2])  # the cameras differ per pose, and count


def test_the_least_largest_over_the_angle_misses_no_basin():
    # Envelopes of six steep sinusoids (a point's squared distance about an axis) have basins
    # narrower than the 5° bracket: each value must be at most the envelope's least over 20001
    # angles (an upper bound of its minimum), and at least that less its slope over half a step.
    rng = np.random.default_rng(1)
    n, points = 3000, 6
    a, b, c = rng.uniform(10, 12, (n, points)), rng.normal(0, 3, (n, points)), rng.normal(0, 3, (n, points))
    errors = metrics._AngleErrors((a, b, c), metrics._sinusoids, metrics._sinusoids_lower)
    got = metrics._min_over_angle(errors, np.arange(2), np.full(n, np.inf))  # cutting planes from two points
    theta = np.linspace(0, 2 * np.pi, 20001)
    sampled = np.full(n, np.inf)
    for s in range(0, len(theta), 2000):
        t = theta[s:s + 2000]
        sampled = np.minimum(sampled, (a[..., None] + b[..., None] * np.cos(t) + c[..., None] * np.sin(t))
                             .max(axis=1).min(axis=1))
    assert (got <= sampled + 1e-9).all()
    assert (got >= sampled - np.hypot(b, c).max(axis=1) * np.pi / 20000 - 1e-9).all()


def test_the_bounds_over_an_interval_are_below_every_value_in_it():
    rng = np.random.default_rng(3)
    n, points = 400, 8
    terms = (rng.uniform(10, 12, (n, points)), rng.normal(0, 3, (n, points)), rng.normal(0, 3, (n, points)))
    errors = metrics._AngleErrors(terms, metrics._sinusoids, metrics._sinusoids_lower)
    lo = rng.uniform(0, 2 * np.pi, n)
    hi = lo + rng.uniform(0, np.radians(30), n)
    bound = errors.bound(lo, hi)
    for f in np.linspace(0, 1, 41):
        assert (bound <= errors(lo + f * (hi - lo)).max(axis=1) + 1e-9).all()


def _pixel_lifts(rng, n: int, points: int):
    """MSPD's terms for random poses: an estimate's pixels near the truth's, and the truth's points
    turning about an axis near the camera (100-900 mm away, 30 mm from the axis): fast pixels."""
    camera = np.array([[572.4, 0, 325.3], [0, 573.6, 242.0], [0, 0, 1]])
    base = np.stack([rng.normal(0, 80, (n, points)), rng.normal(0, 80, (n, points)),
                     rng.uniform(100, 900, (n, points))])
    turning = rng.normal(0, 30, (2, 3, n, points))
    lift = [np.einsum("ij,jnp->inp", camera, c) for c in (base, *turning)]
    uv = lift[0][:2] / lift[0][2] + rng.normal(0, 3, (2, n, points))
    return (uv[0], uv[1], *lift[0], *lift[1], *lift[2])


def test_mspds_bound_over_an_interval_is_below_every_value_in_it():
    rng = np.random.default_rng(6)
    errors = metrics._AngleErrors(_pixel_lifts(rng, 400, 8), metrics._pixel_offsets, metrics._pixel_offsets_lower)
    for width in (30.0, 3.0, 0.05):
        lo = rng.uniform(0, 2 * np.pi, 400)
        hi = lo + rng.uniform(0, np.radians(width), 400)
        bound = errors.bound(lo, hi)
        assert (bound > 0).mean() > 0.3  # a bound that says something
        for f in np.linspace(0, 1, 41):
            value = errors(lo + f * (hi - lo)).max(axis=1)
            assert (bound <= value * (1 + 1e-12) + 1e-9).all()


def test_mspds_least_largest_over_the_angle_misses_no_basin():
    # As MSSD's: each value at most the least of 20001 sampled angles (an upper bound of the minimum);
    # without the bound, the search over the 5° bracket misses narrower basins of these poses.
    rng = np.random.default_rng(7)
    n = 1500
    terms = _pixel_lifts(rng, n, 6)
    errors = metrics._AngleErrors(terms, metrics._pixel_offsets, metrics._pixel_offsets_lower)
    got = metrics._min_over_angle(errors, np.arange(2), np.full(n, np.inf))
    theta = np.linspace(0, 2 * np.pi, 20001)
    sampled = np.full(n, np.inf)
    for s in range(0, len(theta), 500):
        t = theta[s:s + 500]
        values = metrics._pixel_offsets(np.cos(t)[None, None], np.sin(t)[None, None],
                                        *(a[..., None] for a in terms))
        sampled = np.minimum(sampled, values.max(axis=1).min(axis=1))
    assert (np.sqrt(got) <= np.sqrt(sampled) + 1e-9).all()
