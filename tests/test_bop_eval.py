"""``pimech bop eval``: BOP19's recalls on a dataset with known symmetries (depth rendered by
raycasting), against bop_toolkit itself (eval_bop19_pose.py's own steps run as published, its
symmetry samples and pose errors), and the errors against brute force and hand-counted pixels."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from pimech.datasets.engine import LocalEngine
from pimech.error_table import ERRORS
from pimech.errors import OptionError, PoseError
from pimech.evaluation import EVALUATION_PRELOAD, EvalDataset, evaluate, read_results
from pimech.evaluation.vsd import vsd
from pimech.metrics import Symmetries, mssd
from tests.support import toolkit
from tests.support.bop_eval import (
    models,
    toolkit_error,
    toolkit_symmetries,
    write_eval_dataset,
    write_results,
)

#: The errors whose reference (the toolkit's scripts) needs no renderer.
GEOMETRIC = ["mssd", "mspd"]


def run(*args):
    done = subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True, timeout=300)
    return done.returncode, done.stdout, done.stderr


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    return root, write_eval_dataset(root)


@pytest.fixture(scope="module")
def bop19(tmp_path_factory):
    """``BOP_PATH`` with this dataset as ``tudl`` (three objects, which the toolkit's tables know),
    scenes 1 and 2, for the toolkit's own scripts; no depth (MSSD and MSPD)."""
    base = tmp_path_factory.mktemp("bop19")
    truths = write_eval_dataset(base / "tudl", depth=False, first_scene=1)
    shutil.copytree(base / "tudl" / "models", base / "tudl" / "models_eval")
    # a ground truth the targets file counts but whose visibility reads 0.09 (BOP's targets and
    # its visibility were computed apart): BOP19 takes each target's inst_count most visible
    info = base / "tudl" / "test" / "000001" / "scene_gt_info.json"
    doc = json.loads(info.read_text())
    doc["0"][0]["visib_fract"] = 0.09
    info.write_text(json.dumps(doc))
    return base, truths


def perfect(truths):
    """An estimate on every ground truth, scored by its visibility (a detector's confidence): where
    a target takes fewer estimates than the image has instances, the most visible come first."""
    return [(s, i, o, v, r, t, 0.5) for (s, i), gts in truths.items() for o, r, t, v in gts]


def moved(rows, change):
    return [(s, i, o, sc, *change(o, r, t, n), tm) for n, (s, i, o, sc, r, t, tm) in enumerate(rows)]


def symmetry_motion(obj: int, r, t, n: int):
    """The pose of the same appearance: the ground truth composed with one of the object's
    symmetries (for the cylinder, a random angle about its axis)."""
    entry = models()[obj][2]
    if obj == 3:
        return r, t
    if obj == 1:
        s = np.array(entry["symmetries_discrete"][n % 3]).reshape(4, 4)
    else:
        centre = np.array(entry["symmetries_continuous"][0]["offset"])
        s = np.eye(4)
        s[:3, :3] = Rotation.from_rotvec([0, 0, 0.37 + n]).as_matrix()
        s[:3, 3] = centre - s[:3, :3] @ centre
        if n % 2:
            s = s @ np.array(entry["symmetries_discrete"][0]).reshape(4, 4)
    return r @ s[:3, :3], r @ s[:3, 3] + t


def scored(tmp_path, root, rows, **kwargs):
    path = write_results(tmp_path / "method_ds-test.csv", rows)
    (result,) = evaluate(path, root, **kwargs)
    return result


def test_perfect_estimates_and_symmetric_ones_score_one(dataset, tmp_path):
    root, truths = dataset
    for rows in (perfect(truths), moved(perfect(truths), symmetry_motion)):
        result = scored(tmp_path, root, rows)
        for name in ERRORS:  # VSD too: a rotation of a 128-gon moves its silhouette by a fraction of a pixel
            assert (result.recalls[name] == 1.0).all(), (name, result.recalls[name])
        assert result.targets == sum(v >= 0.1 for gts in truths.values() for *_, v in gts)
        assert result.to_dict()["bop19_average_recall"] == 1.0


def test_a_motion_that_is_no_symmetry_fails(dataset, tmp_path):
    root, truths = dataset

    def wrong(obj, r, t, n):  # a quarter turn about the box's long axis, a shift of 2 diameters
        if obj == 1:
            return r @ Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), t + r @ [0, 0, 0]
        return r, t + [2 * models()[obj][2]["diameter"], 0, 0]

    result = scored(tmp_path, root, moved(perfect(truths), wrong))
    for name in ERRORS:
        assert result.recalls[name][0] == 0.0
        assert result.recalls[name][-1] < 1.0
    assert result.to_dict()["bop19_average_recall"] < 0.5
    # the box's quarter turn: MSSD is the largest distance a corner moves, well below 0.5 D for
    # 1 x 2 x 3 (so the widest thresholds count it), above 0.05 D
    box = result.object_recalls["mssd"][1]
    assert box[0] == 0.0 and box[-1] == 1.0


def test_known_noise_gives_the_recall_its_distribution_implies(dataset, tmp_path):
    """A shift by d (no rotation error) is MSSD = d exactly: the recall at each threshold is the
    fraction of valid ground truths with d < th · D, and for d uniform on [0, 0.6 D) close to
    th / 0.6 within four standard deviations of that many draws."""
    root, truths = dataset
    rng = np.random.default_rng(5)
    rows, fraction = [], {}
    for (s, i), gts in truths.items():
        for g, (o, r, t, v) in enumerate(gts):
            f = rng.uniform(0, 0.6)
            direction = rng.normal(size=3)
            rows.append((s, i, o, v, r, t + f * models()[o][2]["diameter"] * direction / np.linalg.norm(direction),
                         0.5))  # scored by visibility: the most visible instances are a target's
            fraction[(s, i, g)] = (f, v >= 0.1)
    result = scored(tmp_path, root, rows, errors=["mssd"])
    valid = np.array([f for f, ok in fraction.values() if ok])
    for th, got in zip(ERRORS["mssd"].thresholds, result.recalls["mssd"], strict=True):
        # Two instances of one object in an image: an estimate may take the other one when that
        # is nearer, so the recall is at least the fraction of shifts below the threshold.
        assert got >= (valid < th).mean() - 1e-12
        p = th / 0.6
        assert abs(got - p) <= 4 * np.sqrt(p * (1 - p) / len(valid)) + 1e-12


def test_counts_match_bop_toolkits_with_two_files_missing_and_duplicate_estimates(bop19, tmp_path):
    # eval_bop19_pose.py's own steps (its eval_calc_errors.py and eval_calc_scores.py, run as
    # published) on two files with missing estimates, duplicates and an object no target names
    base, truths = bop19
    rng = np.random.default_rng(2)
    rows = []
    for n, ((s, i), gts) in enumerate(sorted(truths.items())):
        for g, (o, r, t, _) in enumerate(gts):
            if (n + g) % 5 == 0:
                continue  # a missing estimate
            noisy = Rotation.from_rotvec(rng.normal(size=3) * 0.05).as_matrix() @ r
            rows.append((s, i, o, float(rng.uniform()), noisy, t + rng.normal(size=3) * 4, 0.5))
            if g % 3 == 0:  # a duplicate, lower score: only the targets' count of best ones are scored
                rows.append((s, i, o, 0.01, r, t, 0.5))
    rows.append((1, 0, 7, 0.9, np.eye(3), np.zeros(3), 0.5))  # an object no target names: ignored
    other = [(s, i, o, sc, r, t + [3.0, 0, 0], tm) for s, i, o, sc, r, t, tm in rows]
    results = tmp_path / "results"
    results.mkdir()
    paths = [write_results(results / "a_tudl-test.csv", rows), write_results(results / "b_tudl-test.csv", other)]
    out = evaluate(paths, base / "tudl", errors=GEOMETRIC, discretize=0.01)
    assert [s.name for s in out] == ["a_tudl-test.csv", "b_tudl-test.csv"]
    for result, path in zip(out, paths, strict=True):
        for name in GEOMETRIC:
            theirs = toolkit.bop19_recalls(base, results, tmp_path / "eval", path.name, name)
            assert 0.1 < float(np.mean(theirs)) < 1.0  # recalls that the counts could move
            np.testing.assert_allclose(result.recalls[name], theirs, rtol=0, atol=1e-12)


def test_exact_continuous_errors_against_brute_force_and_the_toolkits_samples():
    v, _, entry = models()[2]
    rng = np.random.default_rng(4)
    r_gt = Rotation.random(6, random_state=rng).as_matrix()
    t_gt = rng.normal(size=(6, 3)) * 50 + [0, 0, 700]
    r_est = Rotation.from_rotvec(rng.normal(size=(6, 3)) * 0.2).as_matrix() @ r_gt
    t_est = t_gt + rng.normal(size=(6, 3)) * 3
    exact = mssd(r_est, t_est, r_gt, t_gt, v, Symmetries.from_bop(entry))
    fine = mssd(r_est, t_est, r_gt, t_gt, v, Symmetries.discretized(entry, 0.001))
    coarse = mssd(r_est, t_est, r_gt, t_gt, v, Symmetries.discretized(entry, 0.01))
    # brute force over 3142 angles brackets the exact minimum from above, by at most the
    # distance a point 0.5 D from the axis travels in half a step of 2 pi / 3142: 0.0005 D
    assert (exact <= fine + 1e-9).all() and (fine - exact <= entry["diameter"] * 0.0005 + 1e-9).all()
    assert (coarse >= exact - 1e-9).all()


@pytest.mark.parametrize("obj", sorted(models()))
@pytest.mark.parametrize("step", [0.01, 0.3])
def test_discretized_symmetries_are_the_toolkits_own_set(obj, step):
    # misc.get_symmetry_transformations itself: the identity and every discrete element, each
    # composed with the continuous axis's ceil(pi / step) turns from the angle 0, in its order
    info = models()[obj][2]
    theirs = toolkit.misc.get_symmetry_transformations(info, step)
    ours = Symmetries.discretized(info, step).discrete
    assert ours.shape == (len(theirs), 4, 4)
    for mine, sym in zip(ours, theirs, strict=True):
        assert mine[:3, :3] == pytest.approx(sym["R"], abs=1e-12)
        assert mine[:3, 3] == pytest.approx(np.ravel(sym["t"]), abs=1e-9)


def test_discretize_reproduces_the_toolkit_and_stays_near_the_exact_recall(dataset, tmp_path):
    root, truths = dataset
    rows = moved(perfect(truths), symmetry_motion)
    exact = scored(tmp_path, root, rows, errors=GEOMETRIC)
    sampled = scored(tmp_path, root, rows, discretize=0.01, errors=GEOMETRIC)
    for name in GEOMETRIC:
        assert abs(float(exact.recalls[name].mean()) - float(sampled.recalls[name].mean())) <= 0.05
    # moved about the cylinder's axis, a pose is off by at most half a step sampled (0.005 D for
    # points within D / 2 of the axis), 0 exactly; on the ground truth itself, 0 both ways: the
    # toolkit's samples include the angle 0 (before 2022 they began a step off it)
    def nearest(result):  # per cylinder estimate, its error to its own ground truth (the nearest)
        p = result.pairs
        return np.array([p.errors["mssd"][(p.estimate == e)].min() for e in np.unique(p.estimate[p.obj_id == 2])])

    assert nearest(exact).max() < 1e-6
    assert 0 < nearest(sampled).max() <= 0.005 + 1e-9
    assert nearest(scored(tmp_path, root, perfect(truths), discretize=0.01, errors=GEOMETRIC)).max() < 1e-9


def test_discretize_gives_bop_toolkits_average_recall(bop19, tmp_path):
    # With the toolkit's own 0.01 step, every recall is its own, eval_bop19_pose.py's steps run as
    # published; and every pair's sampled error is its pose_error over its own sampled set.
    base, truths = bop19
    rng = np.random.default_rng(11)
    rows = [(s, i, o, float(rng.uniform()), Rotation.from_rotvec(rng.normal(size=3) * 0.06).as_matrix() @ r,
             t + rng.normal(size=3) * 6, 0.5) for (s, i), gts in sorted(truths.items()) for o, r, t, _ in gts]
    results = tmp_path / "results"
    results.mkdir()
    path = write_results(results / "t_tudl-test.csv", rows)
    (ours,) = evaluate(path, base / "tudl", errors=GEOMETRIC, discretize=0.01)
    for name in GEOMETRIC:
        theirs = toolkit.bop19_recalls(base, results, tmp_path / "eval", path.name, name)
        assert 0.1 < float(np.mean(theirs)) < 0.95  # a recall that errors could move
        np.testing.assert_allclose(ours.recalls[name], theirs, rtol=0, atol=1e-12)
    p = ours.pairs
    estimates = read_results(path)
    files = EvalDataset(base / "tudl")  # the model files' vertices (float32 in the PLY)
    infos = {o: e for o, (_, _, e) in models().items()}
    for k in range(len(p.estimate)):
        obj, e = int(p.obj_id[k]), int(p.estimate[k])
        args = (estimates.rotation[e], estimates.translation[e], p.gt_rotation[k], p.gt_translation[k],
                files.points(obj), toolkit_symmetries(infos[obj], 0.01), p.camera[k])
        assert p.errors["mssd"][k] == pytest.approx(toolkit_error("mssd", *args) / infos[obj]["diameter"], abs=1e-9)
        assert p.errors["mspd"][k] == pytest.approx(toolkit_error("mspd", *args), abs=1e-9)  # 640 px wide


def test_visibility_and_the_most_visible_rule(dataset, tmp_path):
    root, truths = dataset
    rows = perfect(truths)
    strict = scored(tmp_path, root, rows, visib_gt_min=0.5, errors=["mssd"])
    assert strict.targets == sum(v >= 0.5 for gts in truths.values() for *_, v in gts)
    assert strict.recalls["mssd"].tolist() == [1.0] * 10
    most = scored(tmp_path, root, rows, visib_gt_min=-1, errors=["mssd"])  # BOP19's own rule, the default
    # inst_count (the instances at least 0.1 visible) most visible ones: those the 0.1 rule takes
    assert most.targets == sum(v >= 0.1 for gts in truths.values() for *_, v in gts)
    assert most.recalls["mssd"].tolist() == [1.0] * 10
    assert scored(tmp_path, root, rows, errors=["mssd"]).targets == most.targets


def test_bad_input_is_named(dataset, tmp_path):
    root, truths = dataset
    good = write_results(tmp_path / "ok.csv", perfect(truths))
    lines = good.read_text().splitlines()
    cases = {
        "fields": lines[:3] + ["0,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 0"],
        "numbers": lines[:3] + ["0,0,1,1.0,1 0 0 0 1 0 0 0,0 0 0,0.5"],
        "text": lines[:3] + ["0,0,1,high,1 0 0 0 1 0 0 0 1,0 0 0,0.5"],
        "rotation": lines[:3] + ["0,0,1,1.0,2 0 0 0 1 0 0 0 1,0 0 0,0.5"],
        "id": lines[:3] + ["0,0.5,1,1.0,1 0 0 0 1 0 0 0 1,0 0 0,0.5"],
        "time": lines[:3] + [lines[2].rsplit(",", 1)[0] + ",0.9"],
    }
    for name, body in cases.items():
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join(body) + "\n")
        with pytest.raises(PoseError) as exc:
            evaluate(path, root)
        assert str(path) in str(exc.value) or path.name in str(exc.value), name
    with pytest.raises(OptionError):
        evaluate(good, root, errors=["adi"])
    with pytest.raises(OptionError):
        evaluate(good, root, discretize=2.0)
    bare = tmp_path / "no_depth"
    write_eval_dataset(bare, scenes=1, images=1, depth=False)
    with pytest.raises(PoseError, match="depth"):
        evaluate(write_results(tmp_path / "one.csv", perfect({k: v for k, v in truths.items() if k == (0, 0)})), bare)


def test_the_command_line_scores_writes_outside_the_dataset_and_errs_in_one_line(dataset, tmp_path):
    root, truths = dataset
    results = write_results(tmp_path / "m_ds-test.csv", perfect(truths))
    out = tmp_path / "scores.json"
    table = tmp_path / "errors.parquet"
    code, _, err = run("bop", "eval", str(results), str(root), "--out", str(out), "--errors-table", str(table))
    assert code == 0, err
    doc = json.loads(out.read_text())["m_ds-test.csv"]
    assert doc["bop19_average_recall"] == 1.0 and len(doc["recalls"]["vsd"]) == 100
    assert set(doc["objects"]) == {"1", "2", "3"} and doc["bop19_average_time_per_image"] == 0.5
    # one row per (estimate, ground truth of its object in its image)
    assert len(read_results(results)) == sum(len(gts) for gts in truths.values())
    written = pq.read_table(table)
    targets = json.loads((root / "test_targets_bop19.json").read_text())
    instances = {(t["scene_id"], t["im_id"], t["obj_id"]): t["inst_count"] for t in targets}
    assert written.num_rows == sum(n * sum(o == obj for o, *_ in truths[(s, i)])
                                   for (s, i, obj), n in instances.items())
    assert {"mssd", "mspd", "vsd_tau0.05", "vsd_tau0.5"} <= set(written.column_names)
    code, _, err = run("bop", "eval", str(results), str(root), "--out", str(root / "scores.json"))
    assert code == 2 and "inside the input" in err and err.count("\n") == 1
    assert not (root / "scores.json").exists()
    bad = tmp_path / "bad.csv"
    bad.write_text("scene_id,im_id,obj_id,score,R,t,time\n0,0,1\n")
    code, _, err = run("bop", "eval", str(bad), str(root))
    assert code == 2 and "line 2" in err and err.count("\n") == 1
    # A depth image that is none, found by a worker process: the same one line.
    broken = tmp_path / "broken"
    written = write_eval_dataset(broken, scenes=1, images=2)
    (broken / "test" / "000000" / "depth" / "000001.png").write_bytes(b"\x89PNG\r\n\x1a\nno image")
    results = write_results(tmp_path / "b_ds-test.csv", perfect(written))
    code, _, err = run("bop", "eval", str(results), str(broken), "--errors", "vsd", "--jobs", "2")
    assert code == 2 and "000001.png: is not a readable depth image" in err and err.count("\n") == 1


def test_vsd_counts_the_pixels_as_bop_toolkit_defines_them():
    """Two of three visible pixels in both masks, one of them 1 mm off; the third only in the
    estimate's: (pixels off by tau or more + pixels in one mask only) / pixels in either."""
    test = np.array([[5.0, 5.0], [5.0, 5.0]])
    gt = np.array([[5.0, 5.0], [0.0, 0.0]])
    est = np.array([[5.0, 6.0], [5.0, 0.0]])
    got = vsd(test, est, gt, delta=1.0, taus=np.array([0.5, 2.0]), diameter=1.0)
    np.testing.assert_allclose(got, [2 / 3, 1 / 3], rtol=0, atol=1e-15)
    occluded = vsd(np.array([[1.0]]), np.array([[5.0]]), np.array([[5.0]]), 1.0, np.array([0.5]), 1.0)
    assert occluded.tolist() == [1.0]  # hidden behind something nearer in both poses: nothing visible
    missing = vsd(np.array([[0.0]]), np.array([[5.0]]), np.array([[5.0]]), 1.0, np.array([0.5]), 1.0)
    assert missing.tolist() == [0.0]  # no measurement there: visible, and the same


def test_detected_symmetries_score_symmetric_estimates_as_the_published_ones(dataset, tmp_path):
    """pimech's own analysis of the models (a box D2, a cylinder D_inf, a polytope C1) gives the
    groups the dataset's file lists: estimates moved by those symmetries still score 1."""
    root, truths = dataset
    rows = moved(perfect(truths), symmetry_motion)
    result = scored(tmp_path, root, rows, symmetries="detected", errors=GEOMETRIC)
    for name in GEOMETRIC:
        assert (result.recalls[name] == 1.0).all(), (name, result.recalls[name])
    with pytest.raises(OptionError):
        scored(tmp_path, root, rows, symmetries="neither-a-source-nor-a-file", errors=["mssd"])


def test_a_results_file_without_estimates_scores_zero_without_a_warning(dataset, tmp_path, recwarn):
    root, _ = dataset
    path = tmp_path / "none_ds-test.csv"
    path.write_text("scene_id,im_id,obj_id,score,R,t,time\n")
    (result,) = evaluate(path, root, errors=["mssd"])
    assert result.estimates == 0 and result.targets > 0 and (result.recalls["mssd"] == 0).all()
    assert result.time_per_image == -1.0
    assert not [w for w in recwarn if not issubclass(w.category, DeprecationWarning)]


def test_worker_processes_give_the_errors_of_one_process_to_the_bit(dataset, tmp_path):
    # Tasks carry the arrays and files they need (a Dask cluster's workers have no dataset
    # folder): two forked workers must compute exactly what this process does.
    root, truths = dataset
    rng = np.random.default_rng(8)
    rows = [(s, i, o, float(rng.uniform()), Rotation.from_rotvec(rng.normal(size=3) * 0.04).as_matrix() @ r,
             t + rng.normal(size=3) * 5, 0.2) for (s, i), gts in sorted(truths.items()) for o, r, t, _ in gts]
    results = write_results(tmp_path / "w_ds-test.csv", rows)
    (here,) = evaluate(results, root)
    engine = LocalEngine(2, EVALUATION_PRELOAD)
    try:
        (there,) = evaluate(results, root, engine=engine)
    finally:
        engine.close()
    assert set(here.pairs.errors) == set(ERRORS)
    for name, values in here.pairs.errors.items():
        np.testing.assert_array_equal(there.pairs.errors[name], values)
        assert 0 < float(np.mean(values)) and np.ptp(values) > 0  # errors that could differ
    assert here.to_dict() == there.to_dict()
