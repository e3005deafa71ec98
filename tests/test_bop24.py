"""``pimech bop eval --protocol bop24``: BOP 2024/2025's 6D detection scores against bop_toolkit's
``eval_bop24_pose.py`` run as it is published, on a dataset made here (named ``tudl``, whose three
objects the toolkit's tables know: a box, a cylinder, a polytope)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from pimech.error_table import DETECTION_ERRORS, MAX_ESTIMATES_PER_IMAGE
from pimech.errors import OptionError, PoseError
from pimech.evaluation import evaluate
from pimech.evaluation.detection import coco_ap
from tests.support import toolkit
from tests.support.bop_eval import write_eval_dataset, write_results

#: The keys of ``scores_bop24.json``.
KEYS = ["bop24_mAP_mssd", "bop24_mAP_mssd_mm", "bop24_mAP_mspd", "bop24_mAP", "bop25_mAP", "bop25_mAP_mm",
        "bop24_average_time_per_image"]


@pytest.fixture(scope="module")
def bop(tmp_path_factory):
    """``BOP_PATH`` with the dataset ``tudl``: two scenes (1, 2) of five images, two instances of
    an object in each image, one ground truth barely visible; BOP24's targets (images) only."""
    base = tmp_path_factory.mktemp("bop")
    root = base / "tudl"
    truths = write_eval_dataset(root, targets=False, depth=False, first_scene=1)
    shutil.copytree(root / "models", root / "models_eval")
    images = [{"scene_id": s, "im_id": i} for s, i in sorted(truths)]
    (root / "test_targets_bop24.json").write_text(json.dumps(images))
    return base, truths


def estimates(truths, seed: int):
    """Every kind of estimate detection scores: near each ground truth (a few far off), a second
    estimate of one instance, estimates of no instance, one of an object the image does not hold,
    and one image past the cap of estimates; scores at random, one time per image."""
    rng = np.random.default_rng(seed)
    objects = {g[0] for gts in truths.values() for g in gts}
    rows = []
    for (s, i), gts in sorted(truths.items()):
        time = float(rng.uniform(0.1, 1.0))
        for k, (o, r, t, _) in enumerate(gts):
            spread = rng.choice([0.01, 0.05, 0.15, 0.6])
            turn = Rotation.from_rotvec(rng.normal(size=3) * spread).as_matrix()
            rows.append((s, i, o, float(rng.uniform()), turn @ r, t + rng.normal(size=3) * 40 * spread, time))
            if k == 0:  # a second estimate of the same instance: a false positive once the first matched
                rows.append((s, i, o, float(rng.uniform()), r, t + rng.normal(size=3) * 2, time))
        o = gts[-1][0]  # an estimate of no instance: somewhere else
        rows.append((s, i, o, float(rng.uniform()), Rotation.random(random_state=rng).as_matrix(),
                     np.array([0.0, 0.0, 1400.0]) + rng.normal(size=3) * 50, time))
        absent = objects - {g[0] for g in gts}
        if absent:  # an object the image does not hold: not scored
            rows.append((s, i, absent.pop(), 0.99, np.eye(3), np.array([0.0, 0.0, 700.0]), time))
        if (s, i) == (1, 0):  # past the cap: boxes scored above half, most far off, push some out
            r, t = gts[0][1], gts[0][2]
            rows += [(s, i, 1, float(rng.uniform(0.5, 1.0)), r, t + rng.normal(size=3) * 30, time)
                     for _ in range(MAX_ESTIMATES_PER_IMAGE)]
    return rows


def toolkit_scores(base, tmp_path, rows, name="method_tudl-test.csv"):
    results, evaluation = tmp_path / "results", tmp_path / "eval"
    results.mkdir(exist_ok=True)
    write_results(results / name, rows)
    return toolkit.bop24_scores(base, results, evaluation, name), results / name


@pytest.mark.timeout(600)
def test_every_key_is_the_toolkits_own_with_its_samples_and_near_it_exactly(bop, tmp_path):
    base, truths = bop
    rows = estimates(truths, seed=5)
    theirs, path = toolkit_scores(base, tmp_path, rows)
    sampled = evaluate(path, base / "tudl", discretize=0.01)[0].to_dict()  # bop24 by the targets file
    exact = evaluate(path, base / "tudl", protocol="bop24")[0].to_dict()
    for key in KEYS:
        assert sampled[key] == pytest.approx(theirs[key], abs=1e-6), key
        assert exact[key] == pytest.approx(theirs[key], abs=0.01), key
    assert 0.2 < theirs["bop24_mAP"] < 0.9  # scores that errors, ranks and the cap could move
    assert sampled["counts"]["scored"] < len(rows)  # the cap and the absent object left estimates out


@pytest.mark.timeout(600)
def test_a_dataset_of_several_sensors_is_read_from_its_evaluation_sensors_files(tmp_path):
    # XYZ-IBD is evaluated on its XYZ camera: scene_gt_xyz.json and the rest, images 1440 pixels wide
    # (so MSPD's thresholds scale by 640/1440), as the toolkit's dataset_params say; no camera.json.
    base = tmp_path / "bop"
    root = base / "xyzibd"
    truths = write_eval_dataset(root, scenes=1, images=4, targets=False, depth=False, first_scene=1, sensor="xyz",
                                number={3: 4})
    info = json.loads((root / "models" / "models_info.json").read_text())
    for obj in toolkit.dataset_params.get_model_params(str(base), "xyzibd", "eval")["obj_ids"]:
        if str(obj) not in info:  # the toolkit loads every model of the dataset: copies of the polytope
            shutil.copy(root / "models" / "obj_000004.ply", root / "models" / f"obj_{obj:06d}.ply")
            info[str(obj)] = info["4"]
    (root / "models" / "models_info.json").write_text(json.dumps(info))
    shutil.copytree(root / "models", root / "models_eval")
    (root / "test_targets_bop24.json").write_text(json.dumps([{"scene_id": s, "im_id": i} for s, i in sorted(truths)]))
    rows = estimates(truths, seed=9)
    theirs, path = toolkit_scores(base, tmp_path, rows, name="method_xyzibd-test.csv")
    sampled = evaluate(path, root, discretize=0.01)[0].to_dict()
    for key in KEYS:
        assert sampled[key] == pytest.approx(theirs[key], abs=1e-6), key
    classic = tmp_path / "classic" / "tudl"  # the same files read as one camera's 640 pixels: MSPD differs
    shutil.copytree(root, classic)
    for scene in classic.glob("test/*"):
        for name in ("scene_gt", "scene_gt_info", "scene_camera"):
            (scene / f"{name}_xyz.json").rename(scene / f"{name}.json")
    (classic / "camera.json").write_text(json.dumps({"width": 640, "height": 480}))
    narrow = evaluate(path, classic, discretize=0.01)[0].to_dict()
    assert narrow["bop24_mAP_mssd"] == pytest.approx(sampled["bop24_mAP_mssd"], abs=1e-12)
    assert narrow["bop24_mAP_mspd"] < sampled["bop24_mAP_mspd"]


def test_ground_truth_copies_score_one_on_every_key(bop, tmp_path):
    base, truths = bop
    rows = [(s, i, o, 1.0, r, t, 0.5) for (s, i), gts in sorted(truths.items()) for o, r, t, _ in gts]
    path = write_results(tmp_path / "gt_tudl-test.csv", rows)
    got = evaluate(path, base / "tudl")[0].to_dict()
    for key in KEYS[:-1]:
        assert got[key] == pytest.approx(1.0, abs=1e-12), key
    assert got["bop24_average_time_per_image"] == pytest.approx(0.5)


def test_the_cap_is_by_score_per_image(bop, tmp_path):
    # a perfect estimate ranked below 100 others of its image is not scored: its instance is missed
    base, truths = bop
    rows = [(s, i, o, 1.0, r, t, 0.5) for (s, i), gts in sorted(truths.items()) for o, r, t, _ in gts]
    (o, r, t, _) = truths[(1, 0)][0]
    far = [(1, 0, o, 0.9, r, t + [500.0, 0, 0], 0.5)] * MAX_ESTIMATES_PER_IMAGE
    low = [(s, i, o_, 0.5 if (s, i, k) == (1, 0, 0) else sc, r_, t_, tm)
           for k, (s, i, o_, sc, r_, t_, tm) in enumerate(rows)]
    got = evaluate(write_results(tmp_path / "cap_tudl-test.csv", far + low), base / "tudl")[0]
    assert got.mean_ap("mssd") < 1.0
    kept = evaluate(write_results(tmp_path / "cap_xyzibd-test.csv", far + low), base / "tudl")[0]  # cap 200
    assert kept.scored > got.scored


def test_coco_ap_is_the_toolkits_calc_ap():
    rng = np.random.default_rng(2)
    for _ in range(50):
        hits = rng.uniform(size=int(rng.integers(1, 40))) < 0.6
        total = int(hits.sum() + rng.integers(0, 5)) or 1
        tp, fp = np.cumsum(hits), np.cumsum(~hits)
        rec, pre = tp / total, tp / (tp + fp)
        assert coco_ap(rec, pre) == pytest.approx(toolkit.score.calc_ap(rec, pre), abs=1e-15)
    assert coco_ap(np.zeros(0), np.zeros(0)) == toolkit.score.calc_ap(np.zeros(0), np.zeros(0)) == 0.0


def test_bop24_names_its_errors_and_refuses_others(bop, tmp_path):
    base, _ = bop
    path = write_results(tmp_path / "m_tudl-test.csv", [(1, 0, 1, 1.0, np.eye(3), np.zeros(3), 0.5)])
    with pytest.raises(OptionError, match="bop24 scores its own errors"):
        evaluate(path, base / "tudl", errors=["vsd"])
    with pytest.raises(OptionError, match="none of bop19, bop24"):
        evaluate(path, base / "tudl", protocol="bop23")
    got = evaluate(path, base / "tudl")[0].to_dict()
    assert set(got["thresholds"]) == set(DETECTION_ERRORS)


def test_the_command_line_scores_bop24_and_writes_its_errors_table(bop, tmp_path):
    base, truths = bop
    rows = estimates(truths, seed=7)
    path = write_results(tmp_path / "cli_tudl-test.csv", rows)
    out, table = tmp_path / "scores.json", tmp_path / "errors.parquet"
    done = subprocess.run([sys.executable, "-m", "pimech.cli", "bop", "eval", str(path), str(base / "tudl"),
                           "--out", str(out), "--errors-table", str(table), "--jobs", "2"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    scores = json.loads(out.read_text())["cli_tudl-test.csv"]
    assert scores["bop24_mAP"] == pytest.approx(evaluate(path, base / "tudl")[0].to_dict()["bop24_mAP"], abs=1e-12)
    assert "mAP_mssd_mm" in done.stderr.splitlines()[-1]
    columns = pq.read_table(table).column_names
    assert {"mssd", "mssd_mm", "mspd"} <= set(columns)
    bad = subprocess.run([sys.executable, "-m", "pimech.cli", "bop", "eval", str(path), str(base / "tudl"),
                          "--protocol", "bop24", "--errors", "vsd"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "bop24 scores its own errors" in bad.stderr


def test_an_image_the_targets_name_and_the_dataset_lacks_is_named(bop, tmp_path):
    base, _ = bop
    copy = tmp_path / "tudl"
    shutil.copytree(base / "tudl", copy)
    targets = json.loads((copy / "test_targets_bop24.json").read_text())
    (copy / "test_targets_bop24.json").write_text(json.dumps(targets + [{"scene_id": 1, "im_id": 99}]))
    path = write_results(tmp_path / "m_tudl-test.csv", [(1, 0, 1, 1.0, np.eye(3), np.zeros(3), 0.5)])
    with pytest.raises(PoseError, match="has no image 99, which the targets name"):
        evaluate(path, copy)


def test_hot3d_reads_each_scene_from_its_own_sensor_and_refuses_fisheye_cameras(tmp_path):
    root = tmp_path / "hot3d"  # scene 1300: a Quest 3 test scene, evaluated on its gray1 camera
    truths = write_eval_dataset(root, scenes=1, images=2, targets=False, depth=False, first_scene=1300,
                                sensor="gray1")
    rows = [(s, i, o, 1.0, r, t, 0.5) for (s, i), gts in sorted(truths.items()) for o, r, t, _ in gts]
    path = write_results(tmp_path / "gt_hot3d-test.csv", rows)
    assert evaluate(path, root, protocol="bop24")[0].to_dict()["bop24_mAP"] == pytest.approx(1.0)
    camera = root / "test" / "001300" / "scene_camera_gray1.json"
    fisheye = {k: {"cam_model": {"projection_model_type": "CameraModelType.FISHEYE624"}}
               for k in json.loads(camera.read_text())}
    camera.write_text(json.dumps(fisheye))
    with pytest.raises(PoseError, match="cam_model"):
        evaluate(path, root, protocol="bop24")
    (root / "test" / "001300").rename(root / "test" / "005000")  # a scene of neither sensor
    with pytest.raises(PoseError, match="none of the scenes"):
        moved = write_results(tmp_path / "x_hot3d-test.csv", [(5000, *row[1:]) for row in rows])
        evaluate(moved, root, protocol="bop24")
