"""Whole datasets: BOP dataset conversion, model collections on local processes and
on a real Dask cluster, the shared cache, Parquet and Arrow pose tables."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import pimech
import pimech.analysis
from pimech import poseio
from pimech.datasets.collection import models_info
from pimech.datasets.engine import ANALYSIS_PRELOAD, DaskEngine, LocalEngine
from tests.support.bop_dataset import MODELS, write_dataset
from tests.support.bop_eval import write_eval_dataset, write_results
from tests.support.probe import WARM_MODULES
from tests.support.servers import free_port

pytestmark = pytest.mark.timeout(600)


def run(*args, timeout=300):
    proc = subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True,
                          timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def records(path: Path) -> dict[str, list]:
    return json.loads(path.read_text())


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("bop") / "ds")


@pytest.fixture(scope="module")
def converted(dataset, tmp_path_factory):
    # One report cache for the three conversions: the first analyses the models, the others read them.
    cache = f"sqlite:///{tmp_path_factory.mktemp('reports') / 'cache.sqlite3'}"
    out = {}
    for target, frame in (("principal", None), ("canonical", None), ("canonical", "principal")):
        dest = tmp_path_factory.mktemp(f"{target}_{frame}")
        args = ["bop", "convert", str(dataset), str(dest), "--to", target, "--jobs", "2", "--cache", cache,
                "--quiet"] + (["--frame", frame] if frame else [])
        code, stdout, err = run(*args)
        assert code == 0, err
        assert "4 scenes" not in stdout and "3 scenes (3 converted" in stdout, stdout
        out[(target, frame)] = dest
    return out


def scene_files(root: Path):
    return sorted(root.glob("*/*/scene_gt.json"))


def test_layout_keys_and_other_objects_are_kept(dataset, converted):
    out = converted[("canonical", None)]
    assert sorted(p.relative_to(out) for p in scene_files(out)) == \
        sorted(p.relative_to(dataset) for p in scene_files(dataset))
    assert not list(out.rglob("scene_camera.json"))  # other files of a scene are not copied
    assert {"models_info.json", "pimech_frames.json"} <= {p.name for p in out.iterdir()}
    frames = json.loads((out / "pimech_frames.json").read_text())
    assert {int(k): v["group"] for k, v in frames.items()} == {k: g for k, (_, g, _) in MODELS.items()}
    for src in scene_files(dataset):
        a, b = records(src), records(out / src.relative_to(dataset))
        sym = records((out / src.relative_to(dataset)).with_name("scene_gt_sym.json"))
        assert list(a) == list(b) == list(sym)
        for image in a:
            for ra, rb, s in zip(a[image], b[image], sym[image], strict=True):
                assert set(ra) == set(rb) and ra["note"] == rb["note"] and ra["obj_id"] == rb["obj_id"]
                if ra["obj_id"] not in MODELS:
                    assert rb == ra and s is None  # no model: passed through unchanged
                else:
                    assert {"sym_index", "sym_angle_deg"} == set(s)


def model_points(dataset: Path, obj: int) -> np.ndarray:
    return pimech.load(dataset / "models" / f"obj_{obj:06d}.ply").vertices


def assert_same_poses(expected_root, actual_root):
    """Every record of every scene under ``actual_root`` has the pose of its counterpart."""
    for src in scene_files(expected_root):
        a, b = records(src), records(actual_root / src.relative_to(expected_root))
        for image in a:
            for ra, rb in zip(a[image], b[image], strict=True):
                np.testing.assert_allclose(rb["cam_R_m2c"], ra["cam_R_m2c"], atol=1e-9)
                np.testing.assert_allclose(rb["cam_t_m2c"], ra["cam_t_m2c"], atol=1e-9)


def test_principal_round_trip(dataset, converted, tmp_path):
    back = tmp_path / "back"
    code, _, err = run("bop", "convert", str(converted[("principal", None)]), str(back), "--to", "original",
                       "--models", str(dataset / "models"), "--cache", "off", "--quiet", "--jobs", "1")
    assert code == 0, err
    assert_same_poses(dataset, back)


def test_canonical_labels_are_the_same_physical_poses_and_idempotent(dataset, converted, tmp_path):
    out = converted[("canonical", None)]
    for src in scene_files(dataset):
        a, b = records(src), records(out / src.relative_to(dataset))
        for image in a:
            for ra, rb in zip(a[image], b[image], strict=True):
                obj = ra["obj_id"]
                if obj not in MODELS:
                    continue
                x = model_points(dataset, obj)
                seen = x @ np.reshape(ra["cam_R_m2c"], (3, 3)).T + ra["cam_t_m2c"]
                canon = x @ np.reshape(rb["cam_R_m2c"], (3, 3)).T + rb["cam_t_m2c"]
                # The same surface in the camera: vertices on vertices (on the same circles
                # for continuous groups, within the tessellation).
                group = MODELS[obj][1]
                bound = (1e-6 if group in ("D6", "C1") else 0.02) * np.ptp(x, axis=0).max()
                assert cKDTree(seen).query(canon)[0].max() < bound
    again = tmp_path / "again"
    code, _, err = run("bop", "convert", str(out), str(again), "--to", "canonical", "--models",
                       str(dataset / "models"), "--cache", "off", "--quiet", "--jobs", "1")
    assert code == 0, err
    assert_same_poses(out, again)


def test_canonical_pa_frame_labels_express_the_model_frame_ones(dataset, converted):
    pa, model = converted[("canonical", "principal")], converted[("canonical", None)]
    frames = json.loads((pa / "pimech_frames.json").read_text())
    for path in scene_files(pa):
        a, b = records(path), records(model / path.relative_to(pa))
        for image in a:
            for ra, rb in zip(a[image], b[image], strict=True):
                if ra["obj_id"] not in MODELS:
                    continue
                v = np.asarray(frames[str(ra["obj_id"])]["rotation"])
                c = np.asarray(frames[str(ra["obj_id"])]["origin"])
                r_pa = np.reshape(ra["cam_R_m2c"], (3, 3))
                r = r_pa @ v.T
                np.testing.assert_allclose(np.reshape(rb["cam_R_m2c"], (3, 3)), r, atol=1e-9)
                np.testing.assert_allclose(rb["cam_t_m2c"], np.asarray(ra["cam_t_m2c"]) - r @ c, atol=1e-8)


#: What a conversion whose models all come from the cache has no use for: the analysis and its
#: geometry libraries, the review page's, and the compiled kernels (a few scenes never pay their load).
NOT_FOR_A_CACHED_CONVERSION = ("open3d", "trimesh", "plotly", "scipy", "numba", "fast_simplification",
                               "pimech.analysis", "pimech._kernels", "pimech.view.review")


def test_a_dataset_whose_models_are_cached_converts_without_loading_the_analysis(dataset, tmp_path):
    cache = f"sqlite:///{tmp_path / 'c.sqlite3'}"
    args = ["bop", "convert", str(dataset), "OUT", "--to", "canonical", "--jobs", "1", "--cache", cache, "--quiet"]
    first = run(*[str(tmp_path / "first") if a == "OUT" else a for a in args])
    assert first[0] == 0, first[2]
    probe = ("import sys, runpy; sys.argv = ['pimech', *sys.argv[1:]]\n"
             "try:\n    runpy.run_module('pimech.cli', run_name='__main__')\n"
             "except SystemExit as exc:\n    assert not exc.code, exc.code\n"
             f"unused = {set(NOT_FOR_A_CACHED_CONVERSION)!r}\n"
             "sys.stderr.write('LOADED ' + ','.join(sorted(set(sys.modules) & unused)))\n")
    proc = subprocess.run([sys.executable, "-c", probe, *[str(tmp_path / "again") if a == "OUT" else a for a in args]],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "LOADED", proc.stderr
    assert tree(tmp_path / "again") == tree(tmp_path / "first")  # the same output as the run that analysed


def test_bad_scenes_and_models_are_listed_and_do_not_stop_the_others(tmp_path):
    ds = write_dataset(tmp_path / "ds", splits={"test": 3})
    (ds / "test" / "000000" / "scene_gt.json").write_text("{broken")
    bad = records(ds / "test" / "000001" / "scene_gt.json")
    image = next(iter(bad))
    bad[image][2]["cam_R_m2c"] = [1, 0, 0, 0, 1, 0, 0, 0, -1]
    (ds / "test" / "000001" / "scene_gt.json").write_text(json.dumps(bad))
    (ds / "models" / "obj_000008.ply").write_bytes(b"")
    code, stdout, err = run("bop", "convert", str(ds), str(tmp_path / "out"), "--to", "canonical",
                            "--cache", "off", "--quiet", "--jobs", "1")
    assert code == 1
    assert "test/000000/scene_gt.json: invalid JSON" in err
    assert f"test/000001/scene_gt.json: image {image}, record 2" in err and "determinant" in err
    assert "obj_000008.ply: file is empty" in err
    assert (tmp_path / "out" / "test" / "000002" / "scene_gt.json").is_file()
    assert not (tmp_path / "out" / "test" / "000001" / "scene_gt.json").exists()
    assert "3 scenes (1 converted, 0 already done, 2 failed)" in stdout
    for args, message in ((["--to", "sideways"], "invalid choice"),
                          (["--to", "principal", "--frame", "model"], "--frame: applies to canonical labels only"),
                          (["--to", "principal", "--split", "nope"], "is not a folder"),
                          (["--to", "principal", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach")):
        code, _, err = run("bop", "convert", str(ds), str(tmp_path / "o2"), "--cache", "off", *args)
        assert code == 2 and err.count("\n") == 1 and message in err, err


def test_killed_conversion_resumes_to_the_same_output(tmp_path):
    ds = write_dataset(tmp_path / "ds", splits={"train_pbr": 24}, images=150, per_image=6)
    whole = tmp_path / "whole"
    args = ["--to", "canonical", "--cache", f"sqlite:///{tmp_path / 'c.sqlite3'}", "--quiet", "--jobs", "1"]
    code, _, err = run("bop", "convert", str(ds), str(whole), *args)
    assert code == 0, err
    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-m", "pimech.cli", "bop", "convert", str(ds), str(part), *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(part.glob("*/*/.pimech_scene.json"))) < 3:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list(part.glob("*/*/.pimech_scene.json")))
    assert 3 <= done_before < 24
    code, stdout, err = run("bop", "convert", str(ds), str(part), *args, "--resume")
    assert code == 0, err
    assert f"{done_before} already done" in stdout or f"{done_before - 1} already done" in stdout
    assert tree(part) == tree(whole)


def digest_tree(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (links not followed): a file's hash, a link's target, a folder."""
    import hashlib
    import os

    out = {}
    for p in sorted(root.rglob("*")):
        key = str(p.relative_to(root))
        if p.is_symlink():
            out[key] = "-> " + os.readlink(p)
        elif p.is_file():
            out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[key] = "dir" if p.is_dir() else "special"
    return out


def test_bop_convert_never_writes_inside_its_input_nor_over_files_it_did_not_write(tmp_path):
    ds = write_dataset(tmp_path / "ds", splits={"train": 2, "test": 1}, images=2, per_image=2)
    before = digest_tree(ds)
    base = ["--to", "canonical", "--cache", "off", "--quiet", "--jobs", "1"]
    # OUT/train is a link into the dataset's own split (linked splits are common).
    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / "train").symlink_to(ds / "train")
    for out in (linked, ds / "models", ds / "train" / "000000"):
        code, _, err = run("bop", "convert", str(ds), str(out), *base)
        assert code == 2 and err.count("\n") == 1 and "inside the input" in err, err
    assert digest_tree(ds) == before
    assert sorted(p.name for p in linked.iterdir()) == ["train"]

    # Other programs' temporary files, and a hand-made models_info.json, are left alone.
    out = tmp_path / "out"
    (out / ".cache").mkdir(parents=True)
    foreign = {out / ".other.tmp": b"a", out / ".cache" / ".x.tmp": b"b",
               out / ".models_info.json.abc.tmp": b"c"}
    for path, data in foreign.items():
        path.write_bytes(data)
    (out / "models_info.json").write_text('{"1": {"diameter": 1.0}}')
    code, _, err = run("bop", "convert", str(ds), str(out), *base)
    assert code == 2 and "models_info.json: exists and is not what pimech wrote" in err, err
    assert (out / "models_info.json").read_text() == '{"1": {"diameter": 1.0}}'
    assert not (out / "train").exists()
    (out / "models_info.json").unlink()
    code, stdout, err = run("bop", "convert", str(ds), str(out), *base)
    assert code == 0 and "3 scenes (3 converted" in stdout, err
    assert all(path.read_bytes() == data for path, data in foreign.items())
    assert not list(out.rglob("*.pimech.tmp"))
    assert digest_tree(ds) == before
    mask = os.umask(0)
    os.umask(mask)
    assert (out / "train" / "000000" / "scene_gt.json").stat().st_mode & 0o777 == 0o666 & ~mask

    # A second run replaces its own outputs; a hand-edited output is never replaced, not even on --resume.
    code, stdout, err = run("bop", "convert", str(ds), str(out), *base)
    assert code == 0 and "3 scenes (3 converted" in stdout, err
    edited = out / "train" / "000001" / "scene_gt.json"
    edited.write_text(edited.read_text().replace("[", "[ ", 1))
    kept = edited.read_bytes()
    for extra in ([], ["--resume"]):
        code, stdout, err = run("bop", "convert", str(ds), str(out), *base, *extra)
        assert code == 1 and "train/000001/scene_gt.json: exists and is not what pimech wrote" in err, err
        assert edited.read_bytes() == kept
    assert "2 already done" in stdout
    assert digest_tree(ds) == before


def test_bop_convert_lists_odd_scene_files_and_refuses_odd_outputs(tmp_path):
    import os

    ds = write_dataset(tmp_path / "ds", splits={"test": 3}, images=2, per_image=2)
    os.unlink(ds / "test" / "000000" / "scene_gt.json")
    os.mkfifo(ds / "test" / "000000" / "scene_gt.json")
    os.unlink(ds / "test" / "000001" / "scene_gt.json")
    (ds / "test" / "000001" / "scene_gt.json").symlink_to(tmp_path / "nowhere.json")
    out = tmp_path / "out"
    (out / "test" / "000002").mkdir(parents=True)
    os.mkfifo(out / "test" / "000002" / ".pimech_scene.json")  # a manifest that would hang a reader
    code, stdout, err = run("bop", "convert", str(ds), str(out), "--to", "principal", "--cache", "off",
                            "--quiet", "--resume", timeout=120)
    assert code == 1, err
    assert "test/000000/scene_gt.json: is a FIFO, not a regular file" in err
    assert "test/000001/scene_gt.json: cannot read file (No such file or directory)" in err
    assert ".pimech_scene.json: is a FIFO, not a regular file" in err
    assert "3 scenes (0 converted, 0 already done, 3 failed)" in stdout
    (tmp_path / "file").write_text("x")
    code, _, err = run("bop", "convert", str(ds), str(tmp_path / "file"), "--to", "principal", "--cache", "off")
    assert code == 2 and "exists and is not a folder" in err and err.count("\n") == 1, err


# ------------------------------------------------------------------ model collections
@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    ds = write_dataset(tmp_path_factory.mktemp("coll") / "ds", splits={"test": 1}, images=1)
    return ds / "models"


def test_models_info_is_the_same_on_every_engine_and_resumes_from_the_cache(models_dir, tmp_path):
    from pimech.cache import open_cache

    store = open_cache(f"sqlite:///{tmp_path / 'c.sqlite3'}")
    one, first = models_info(models_dir, engine=LocalEngine(1), cache=store)
    assert first.computed == len(MODELS) and first.cached == 0
    two, second = models_info(models_dir, engine=LocalEngine(2), cache=store)
    assert second.computed == 0 and second.cached == len(MODELS)  # persisted: nothing recomputed
    three, _ = models_info(models_dir, engine=LocalEngine(2), cache=None)
    assert one == two == three
    assert len(one["1"]["symmetries_discrete"]) == 11 and len(one["2"]["symmetries_continuous"]) == 1


def test_models_info_failures_keep_going(models_dir, tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    for p in models_dir.iterdir():
        (folder / p.name).write_bytes(p.read_bytes())
    (folder / "obj_000042.ply").write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    code, _, err = run("models-info", str(folder), "--output", str(tmp_path / "o.json"), "--cache", "off")
    assert code == 2 and "obj_000042.ply" in err and err.count("\n") == 1
    code, _, err = run("models-info", str(folder), "--output", str(tmp_path / "o.json"), "--cache", "off",
                       "--keep-going")
    assert code == 1 and "failed: " in err and "obj_000042.ply" in err
    assert sorted(json.loads((tmp_path / "o.json").read_text()), key=int) == [str(k) for k in MODELS]


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    port = free_port()
    work = tmp_path_factory.mktemp("dask")
    bin_dir = Path(sys.executable).parent
    procs = [subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    address = f"tcp://127.0.0.1:{port}"
    for _ in range(2):
        procs.append(subprocess.Popen([str(bin_dir / "dask"), "worker", address, "--nthreads", "1",
                                       "--no-dashboard", "--local-directory", str(work),
                                       *[arg for module in ANALYSIS_PRELOAD for arg in ("--preload", module)]],
                                      cwd=work,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    try:
        from distributed import Client

        deadline = time.time() + 120
        client = None
        while time.time() < deadline:
            try:
                client = client or Client(address, timeout=5)
                if len(client.scheduler_info()["workers"]) == 2:
                    break
            except OSError:
                pass
            time.sleep(0.5)
        assert client is not None and len(client.scheduler_info()["workers"]) == 2, "the Dask cluster did not start"
        client.close()
        yield address
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_models_info_on_a_dask_cluster_matches_the_local_run(models_dir, dask_cluster, tmp_path):
    local, dask = tmp_path / "local.json", tmp_path / "dask.json"
    code, _, err = run("models-info", str(models_dir), "--output", str(local), "--cache", "off", "--jobs", "1")
    assert code == 0, err
    code, _, err = run("models-info", str(models_dir), "--output", str(dask), "--cache", "off",
                       "--scheduler", dask_cluster)
    assert code == 0, err
    assert local.read_bytes() == dask.read_bytes()
    engine = DaskEngine(dask_cluster)
    try:
        assert engine.workers == 2
    finally:
        engine.close()


def test_bop_eval_on_a_dask_cluster_matches_the_local_run(dask_cluster, tmp_path):
    # The workers run in their own folder: each task carries its depth images and models.
    root = tmp_path / "ds"
    truths = write_eval_dataset(root, scenes=1, images=4)
    rng = np.random.default_rng(3)
    rows = [(s, i, o, float(rng.uniform()), r, t + rng.normal(size=3) * 6, 0.3)
            for (s, i), gts in sorted(truths.items()) for o, r, t, _ in gts]
    results = write_results(tmp_path / "d_ds-test.csv", rows)
    local, dask = tmp_path / "local.json", tmp_path / "dask.json"
    code, _, err = run("bop", "eval", str(results), str(root), "--out", str(local), "--jobs", "1")
    assert code == 0, err
    code, _, err = run("bop", "eval", str(results), str(root), "--out", str(dask), "--scheduler", dask_cluster)
    assert code == 0, err
    assert local.read_bytes() == dask.read_bytes()
    assert 0 < json.loads(local.read_text())["d_ds-test.csv"]["bop19_average_recall"] < 1


def test_dask_workers_started_with_the_preload_hold_the_analysis_before_any_task(dask_cluster):
    from distributed import Client

    def held() -> dict[str, bool]:  # pickled by value: the workers cannot import the tests
        return {name: name in sys.modules for name in WARM_MODULES}

    with Client(dask_cluster, timeout=20, set_as_default=False) as client:
        found = client.run(held)  # on every worker, beside its tasks
    assert len(found) == 2
    for modules in found.values():
        assert modules == {name: name != "dash" for name in WARM_MODULES}


def test_unreachable_scheduler_fails_clearly(models_dir):
    code, _, err = run("models-info", str(models_dir), "--cache", "off", "--scheduler", "tcp://127.0.0.1:1",
                       timeout=60)
    assert code == 2 and "cannot reach the Dask scheduler" in err and err.count("\n") == 1


# ---------------------------------------------------------------------------- tables
def test_parquet_and_arrow_pose_tables_agree_with_json(dataset, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    model = dataset / "models" / "obj_000001.ply"
    scene = records(next(iter(scene_files(dataset))))
    rows = [r for recs in scene.values() for r in recs]
    table = pa.table({"cam_R_m2c": pa.FixedSizeListArray.from_arrays(
                          pa.array(np.ravel([r["cam_R_m2c"] for r in rows]).astype(float)), 9),
                      "cam_t_m2c": pa.FixedSizeListArray.from_arrays(
                          pa.array(np.ravel([r["cam_t_m2c"] for r in rows]).astype(float)), 3),
                      "obj_id": [r["obj_id"] for r in rows], "note": [r["note"] for r in rows]})
    pq.write_table(table, tmp_path / "poses.parquet")
    (tmp_path / "poses.json").write_text(json.dumps(rows))
    for op in ("to-principal", "canonicalize"):
        for suffix in (".parquet", ".arrow"):
            out = tmp_path / f"out{suffix}"
            code, _, err = run("poses", op, str(model), "--input", str(tmp_path / "poses.parquet"),
                               "--output", str(out), "--cache", "off")
            assert code == 0, err
            got = poseio.read_path(out).table
            code, _, err = run("poses", op, str(model), "--input", str(tmp_path / "poses.json"), "--output",
                               str(tmp_path / "out.json"), "--cache", "off")
            assert code == 0, err
            want = json.loads((tmp_path / "out.json").read_text())
            assert got.column("note").to_pylist() == [r["note"] for r in rows]  # other columns kept
            assert got.column("obj_id").to_pylist() == [r["obj_id"] for r in rows]
            rot = np.asarray(got.column("cam_R_m2c").to_pylist())
            np.testing.assert_allclose(rot, [w["cam_R_m2c"] for w in want], atol=1e-12)
            np.testing.assert_allclose(np.asarray(got.column("cam_t_m2c").to_pylist()),
                                       [w["cam_t_m2c"] for w in want], atol=1e-12)
            if op == "canonicalize":
                mine = [w for w in want if w["obj_id"] == 1]
                idx = np.asarray(got.column("sym_index").to_pylist())
                assert list(idx[idx >= 0]) == [w["sym_index"] for w in mine]
    code, _, err = run("poses", "to-principal", str(model), "--input", str(tmp_path / "poses.parquet"),
                       "--cache", "off")
    assert code == 2 and "--output: a parquet table is written to a file" in err
    # A string obj_id column selected nothing, silently; duplicate pose columns were an internal error.
    bad_tables = {"strings.parquet": table.set_column(2, "obj_id", pa.array([str(r["obj_id"]) for r in rows])),
                  "twice.parquet": table.append_column("cam_t_m2c", table.column("cam_t_m2c"))}
    for name, bad in bad_tables.items():
        pq.write_table(bad, tmp_path / name)
        code, _, err = run("poses", "to-principal", str(model), "--input", str(tmp_path / name),
                           "--output", str(tmp_path / "bad.parquet"), "--cache", "off")
        assert code == 2 and err.count("\n") == 1, err
        assert ("must hold integers" if name == "strings.parquet" else "appears 2 times") in err, err


def test_a_batch_job_and_the_service_share_the_cache(models_dir, tmp_path, monkeypatch):
    import httpx

    from tests.support import shapes
    from tests.support.servers import Server, ply_bytes

    url = f"sqlite:///{tmp_path / 'shared.sqlite3'}"
    code, _, err = run("models-info", str(models_dir), "--output", str(tmp_path / "mi.json"), "--cache", url)
    assert code == 0, err
    srv = Server(url).start()
    try:
        data = (models_dir / "obj_000001.ply").read_bytes()
        r = httpx.post(srv.url + "/v1/objects", content=data, headers={"content-type": "model/ply"}, timeout=60)
        assert r.status_code == 200 and r.json()["source"] == "<upload>"  # computed by the batch job
        assert srv.metric("pimech_analyses_total") == 0
        v, f = shapes.pyramid(9)
        fresh = httpx.post(srv.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                           timeout=60)
        assert fresh.status_code == 201
    finally:
        srv.stop()

    # ... and the other way round: what the service computed is a hit for the library and CLI.
    def must_not_compute(*args, **kwargs):
        raise AssertionError("analysed again instead of served from the cache")

    monkeypatch.setattr(pimech.analysis, "analyze_geometry", must_not_compute)
    report = pimech.analyze(ply_bytes(v, f), format="ply", name="pyramid.ply", cache=url)
    assert report.object_id == fresh.json()["object_id"] and report.source == "pyramid.ply"


def test_the_report_store_writes_the_preview_first_and_the_report_last(models_dir, tmp_path):
    """A report found in the cache always has its preview and its points: read back from the
    SQLite file, their rows were inserted before the report's, and an alias (a collection's)
    after it."""
    import sqlite3

    cache = tmp_path / "c.sqlite3"
    code, _, err = run("models-info", str(models_dir), "--cache", f"sqlite:///{cache}", "--jobs", "1",
                       "--output", str(tmp_path / "info.json"))
    assert code == 0, err
    with sqlite3.connect(cache) as db:
        order = {key: rowid for rowid, key in db.execute("SELECT rowid, id FROM reports")}
    reports = [k for k in order if not k.startswith(("preview-", "points-", "alias-"))]
    assert len(reports) == len(MODELS)
    for object_id in reports:
        assert order[f"preview-{object_id}"] < order[object_id]
        assert order[f"points-{object_id}"] < order[object_id]
    aliases = [k for k in order if k.startswith("alias-")]
    assert len(aliases) == len(MODELS)
    with sqlite3.connect(cache) as db:
        targets = {k: bytes(v).decode() for k, v in db.execute("SELECT id, body FROM reports WHERE id LIKE 'alias-%'")}
    assert all(order[alias] > order[target] for alias, target in targets.items())


def test_one_conversion_at_a_time_writes_an_output_folder(tmp_path):
    """The output folder's lock is a real flock: held by another process, a second run is refused
    before it analyses anything, and nothing is written."""
    import fcntl

    ds = write_dataset(tmp_path / "ds", splits={"train": 1}, images=2, per_image=2)
    out = tmp_path / "out"
    out.mkdir()
    holder = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)
        code, _, err = run("bop", "convert", str(ds), str(out), "--to", "principal", "--cache", "off", "--quiet",
                           "--jobs", "1")
        assert code == 2 and err.count("\n") == 1, err
        assert "another pimech bop convert is writing this folder" in err
        assert list(out.iterdir()) == []
    finally:
        os.close(holder)
    code, _, err = run("bop", "convert", str(ds), str(out), "--to", "principal", "--cache", "off", "--quiet",
                       "--jobs", "1")
    assert code == 0, err  # released: the same run goes through


def test_a_manifest_records_its_files_before_they_are_written(tmp_path):
    """Written owned files are announced first: when writing stops half way (the second target
    cannot be created: its folder's name is taken by a file), the manifest already lists both as
    pending with their hashes, so the first file on disk is known as this job's and a rerun may
    replace it."""
    import hashlib

    from pimech.datasets.outputs import read_manifest, write_owned

    folder = tmp_path / "scene"
    folder.mkdir()
    (folder / "taken").write_bytes(b"not a folder")
    files = {"a.json": b'{"a": 1}', "taken/b.json": b'{"b": 2}'}
    with pytest.raises(OSError):
        write_owned(folder, ".manifest.json", {"input": "x"}, files)
    manifest = read_manifest(folder / ".manifest.json")
    assert manifest["pending"] == {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
    assert manifest["outputs"] == {}
    assert (folder / "a.json").read_bytes() == files["a.json"]
    write_owned(folder, ".manifest.json", {"input": "x"}, {"a.json": b'{"a": 3}'})  # ours: replaced
    assert (folder / "a.json").read_bytes() == b'{"a": 3}'
    assert read_manifest(folder / ".manifest.json")["pending"] == {}
