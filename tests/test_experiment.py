"""experiments/canonical_labels: the numpy parts always; a short training run with JAX."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pimech
from experiments.canonical_labels import data, evaluate, schemes
from experiments.canonical_labels.train import six_d_to_rotation
from pimech import metrics
from pimech.rotations import axis_angle

ROOT = Path(__file__).resolve().parents[1]
SYMMETRIC = [g for g in data.GROUP_TYPES if g != "C1"]


@pytest.fixture(scope="module")
def objects() -> dict[str, tuple[data.ObjectModel, dict[str, schemes.Scheme]]]:
    out = {}
    for obj in data.analytic_objects(seed=0):
        out[obj.group] = (obj, schemes.build_schemes(obj, pimech.analyze((obj.vertices, obj.faces))))
    return out


def test_true_groups_are_symmetries_of_the_shapes(objects):
    for group, (obj, _) in objects.items():
        v = obj.vertices
        for m in obj.symmetries.discrete:
            moved = v @ m[:3, :3].T + m[:3, 3]
            gap = np.linalg.norm(moved[:, None] - v[None], axis=2).min(axis=1).max()
            assert gap < 1e-9 * obj.diameter, group
        for axis, offset in obj.symmetries.continuous:
            d = v - offset
            radii = np.linalg.norm(d - np.outer(d @ axis, axis), axis=1)
            levels = np.unique(np.round(radii / obj.diameter, 9))
            assert len(levels) <= 2, group  # the rim(s) and the points on the axis
    assert [len(objects[g][0].symmetries.discrete) for g in ("C1", "C2", "D2", "D6", "O")] == [1, 2, 4, 12, 24]


def test_pimech_finds_each_true_group(objects):
    for group, (_, sch) in objects.items():
        assert sch["canonical"].detected == group


def test_canonical_labels_of_symmetric_copies_coincide(objects):
    rng = np.random.default_rng(1)
    for group, (obj, sch) in objects.items():
        assert schemes.label_ambiguity(sch["canonical"], obj.symmetries, rng, 500) < 1e-5, group
        if group != "C1":
            # ... which raw labels do not: the diagnostic can fail.
            assert schemes.label_ambiguity(sch["raw"], obj.symmetries, rng, 500) > 30, group


def test_symmetry_loss_is_zero_on_the_group_and_matches_re_sym(objects):
    rng = np.random.default_rng(2)
    for group, (obj, sch) in objects.items():
        g = sch["symmetry_loss"].loss_group
        r = data.random_rotations(300, rng)
        copies = r @ schemes.random_symmetries(obj.symmetries, 300, rng)
        zero = schemes.group_loss(np, copies, r, g.elements, g.axis, g.has_axis)
        assert np.abs(zero).max() < 1e-9, group
        other = data.random_rotations(300, rng)
        loss = schemes.group_loss(np, other, r, g.elements, g.axis, g.has_axis)
        # ‖P − Q‖²_F = 4 (1 − cos angle): the loss is pimech's symmetry-aware error.
        angle = np.degrees(np.arccos(np.clip(1 - loss / 4, -1, 1)))
        np.testing.assert_allclose(angle, metrics.re_sym(other, r, obj.symmetries), atol=1e-4)
        if group != "C1":
            # Another element is closer than the identity for about 1 − 1/|G| of the pairs (C2: half).
            assert (angle < metrics.re(other, r) - 1e-6).mean() > 0.4, group


def test_scores_are_pimech_metrics(objects):
    obj, _ = objects["D6"]
    rng = np.random.default_rng(3)
    truth = data.random_rotations(50, rng)
    copies = truth @ schemes.random_symmetries(obj.symmetries, 50, rng)
    re, mssd = evaluate.score(obj, copies, truth)
    assert re.max() < 1e-5 and mssd.max() < 1e-6 * obj.diameter
    s = evaluate.summarize(re, [metrics.mssd_recall(mssd, obj.diameter)])
    assert s["acc5"] == 1.0 and s["mssd_recall"] == 1.0
    # 12° about a direction that is no symmetry axis: exactly 12° of error, and MSSD says the same as pimech.
    tilt = axis_angle(np.linalg.qr(rng.normal(size=(3, 3)))[0][:, 0], np.radians(12.0))
    off = copies @ tilt
    re, mssd = evaluate.score(obj, off, truth)
    np.testing.assert_allclose(re, metrics.re_sym(off, truth, obj.symmetries))
    assert 0 < re.min() <= re.max() <= 12 + 1e-6
    c = obj.vertices.mean(axis=0)
    np.testing.assert_allclose(mssd, metrics.mssd(off, -off @ c, truth, -truth @ c, obj.vertices, obj.symmetries))
    s = evaluate.summarize(re, [0.5])
    assert s["median_deg"] == pytest.approx(np.median(re), abs=1e-4) and s["acc15"] == 1.0


def test_paper_recipe_as_published(objects):
    d2, cone, cube = objects["D2"][1]["paper"], objects["C_inf"][1]["paper"], objects["O"][1]["paper"]
    # A box has distinct moments: the vertex frame and the 5° grid find D2 ...
    assert d2.detected == "D2"
    # ... but the cone's axis has the largest moment, the one the paper never tests,
    # and the cube's vertex inertia is isotropic (the eigenvectors are noise).
    assert cone.detected == "C1" and cube.detected == "C1"
    obj = objects["D2"][0]
    rng = np.random.default_rng(4)
    right = schemes.paper_recipe(obj, side="right")
    # With the right group, R_PA = V·R (left) still leaves labels ambiguous; R·V does not.
    assert schemes.label_ambiguity(d2, obj.symmetries, rng, 500) > 30
    assert schemes.label_ambiguity(right, obj.symmetries, rng, 500) < 1e-5


def test_paper_axis_classes():
    assert schemes.classify_axis([float(a) for a in range(5, 360, 5)]) is None
    assert schemes.classify_axis([90.0, 180.0, 270.0]) == 4
    assert schemes.classify_axis([180.0]) == 2
    assert schemes.classify_axis([]) == 1
    assert schemes.classify_axis([55.0, 60.0, 65.0, 120.0, 180.0, 240.0, 300.0]) == 6


def test_clouds_are_reproducible_split_by_pose_and_normalised(objects):
    obj = objects["C2"][0]
    a_train, a_test = data.dataset(obj, 40, 10, 64, seed=5)
    b_train, _ = data.dataset(obj, 40, 10, 64, seed=5)
    np.testing.assert_array_equal(a_train.points, b_train.points)
    assert a_train.points.shape == (40, 64, 3) and a_test.points.dtype == np.float32
    gaps = np.linalg.norm(a_train.rotations[:, None] - a_test.rotations[None], axis=(2, 3))
    assert gaps.min() > 1e-6
    np.testing.assert_allclose(a_train.points.mean(axis=1), 0, atol=1e-6)
    assert np.abs(a_train.points).max() < 1.0
    # The cloud is the rotated model: its second moments are R Σ Rᵀ.
    big = data.observe(obj, a_train.rotations[:1], 20000, np.random.default_rng(0))[0].astype(float)
    model = data.observe(obj, np.eye(3)[None], 20000, np.random.default_rng(1))[0].astype(float)
    r = a_train.rotations[0]
    np.testing.assert_allclose(np.cov(big.T), r @ np.cov(model.T) @ r.T, atol=2e-3)
    part, _ = data.dataset(obj, 8, 2, 64, seed=5, partial=True)
    assert part.points.shape == (8, 64, 3)
    assert not np.allclose(part.points, a_train.points[:8])


def test_six_d_representation_gives_rotations():
    x = np.random.default_rng(6).normal(size=(100, 6))
    r = six_d_to_rotation(x, np)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), (100, 3, 3)), atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_allclose(r[:, :, 0], x[:, :3] / np.linalg.norm(x[:, :3], axis=1, keepdims=True))


def _run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "experiments.canonical_labels", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("args, message", [
    (["--groups", "D7"], "--groups: no analytic object for D7; use some of C1, C2, D2, C_inf, D_inf, D6, O"),
    (["--models", "/nonexistent"], "--models /nonexistent: not a folder"),
    (["--jobs", "0"], "--jobs and --steps must be at least 1"),
    (["--seeds", "1,x"], "--seeds '1,x': give distinct whole numbers ≥ 0, comma-separated"),
])
def test_bad_arguments_are_one_line_and_exit_2(args, message, tmp_path):
    out = _run(*args, "--out", str(tmp_path))
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == f"error: {message}"


@pytest.mark.skipif(importlib.util.find_spec("jax") is None or importlib.util.find_spec("optax") is None,
                    reason="the 'experiments' extra (JAX, optax) is not installed")
@pytest.mark.slow
@pytest.mark.timeout(600)
def test_quick_run_trains_and_beats_raw_labels_on_a_cone(tmp_path):
    # 500 steps of the quick run's 800: canonical labels already win clearly there (median 13 against
    # 38 degrees, 10-degree accuracy 0.39 against 0.04), and at half the training time.
    out = _run("--quick", "--groups", "C_inf,C1", "--jobs", "2", "--steps", "500", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr[-2000:]
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["command"] == f"python -m experiments.canonical_labels --quick --groups C_inf,C1 --jobs 2 " \
                                 f"--steps 500 --out {tmp_path}"
    assert results["seeds"] == [0]
    assert set(results["schemes"]) == set(schemes.SCHEMES)
    for scheme in results["schemes"].values():
        assert set(scheme) == {"C_inf", "C1"}
        for figures in scheme.values():
            assert set(figures) == {"median_deg", "mean_deg", "acc5", "acc10", "acc15", "mssd_recall"}
    cone = {s: results["schemes"][s]["C_inf"] for s in schemes.SCHEMES}
    # On a cone the Frobenius loss of raw labels is already minimised by the whole
    # equivalence class (E[R R(a, θ)] = R a aᵀ), so raw labels lose less there than
    # elsewhere; canonical labels must still win clearly.
    assert cone["canonical"]["median_deg"] < 0.8 * cone["raw"]["median_deg"]
    assert cone["canonical"]["acc10"] > cone["raw"]["acc10"] + 0.1
    assert (tmp_path / "cdf.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| C_inf | canonical |" in (tmp_path / "results.md").read_text()
