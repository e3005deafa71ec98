"""The command line: reports, pose files, and one-line errors with exit 2."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import pimech
from pimech.cli import COMMANDS, main
from tests.support import shapes
from tests.support.bad_files import BAD_FILES
from tests.support.formats import write_mesh


def run(*args):
    proc = subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True, timeout=60)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    v, f = shapes.asymmetric()
    return write_mesh(v * 30 + [100, 50, -20], f, tmp_path_factory.mktemp("m") / "obj_000007", "obj")


def pose_records(n, seed=0, obj_id=7):
    rng = np.random.default_rng(seed)
    rs = Rotation.random(n, random_state=rng).as_matrix()
    return [{"cam_R_m2c": r.reshape(9).tolist(), "cam_t_m2c": (rng.normal(size=3) * 100).tolist(),
             "obj_id": obj_id, "note": f"k{i}"} for i, r in enumerate(rs)]


def test_analyze_json(model, capsys):
    assert main(["analyze", str(model), "--json", "--no-symmetry"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("object_id", "kind", "inertia", "centroid", "principal_moments", "rotation", "diameter"):
        assert key in report
    assert report["kind"] == "mesh" and report["inertia"] == "surface"
    assert np.asarray(report["rotation"]).shape == (3, 3)


@pytest.mark.parametrize("layout", ["list", "scene_gt"])
def test_pose_round_trip_keeps_keys(model, tmp_path, layout):
    records = pose_records(5)
    other = {"cam_R_m2c": np.eye(3).reshape(9).tolist(), "cam_t_m2c": [0, 0, 1], "obj_id": 9}
    data = records if layout == "list" else {"0": records[:2], "3": [*records[2:], other]}
    src = tmp_path / "poses.json"
    src.write_text(json.dumps(data))
    pa, back = tmp_path / "pa.json", tmp_path / "back.json"
    assert main(["poses", "to-principal", str(model), "--input", str(src), "--output", str(pa),
                 "--no-symmetry"]) == 0
    assert main(["poses", "to-original", str(model), "--input", str(pa), "--output", str(back),
                 "--no-symmetry"]) == 0
    out_pa, out_back = json.loads(pa.read_text()), json.loads(back.read_text())
    assert type(out_pa) is type(data)
    def flat(d):
        return (d if isinstance(d, list) else [r for k in d for r in d[k]])
    for orig, conv, rt in zip(flat(data), flat(out_pa), flat(out_back), strict=False):
        assert set(orig) == set(conv) == set(rt)
        assert orig.get("note") == conv.get("note")
        np.testing.assert_allclose(rt["cam_R_m2c"], orig["cam_R_m2c"], atol=1e-12)
        np.testing.assert_allclose(rt["cam_t_m2c"], orig["cam_t_m2c"], atol=1e-9)
        if orig["obj_id"] == 9:  # another object's record passes through untouched
            assert conv == orig
        else:
            assert not np.allclose(conv["cam_t_m2c"], orig["cam_t_m2c"])


def test_errors_are_one_line_exit_2(model, tmp_path):
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{not json")
    bad_pose = tmp_path / "bad_pose.json"
    recs = pose_records(4)
    recs[2]["cam_R_m2c"] = [1, 0, 0, 0, 1, 0, 0, 0, -1]
    bad_pose.write_text(json.dumps(recs))
    short = tmp_path / "short.json"
    short.write_text(json.dumps([{"cam_R_m2c": [1, 0, 0], "cam_t_m2c": [0, 0, 0]}]))
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    v, f = shapes.box()
    open_box = write_mesh(v, f[1:], tmp_path / "open_box", "obj")
    cases = [
        (["analyze", str(tmp_path / "missing.ply")], "cannot read file"),
        (["analyze", str(empty)], "file is empty"),
        (["analyze", str(open_box), "--inertia", "volume"], "closed"),
        (["analyze", str(model), "--tolerance", "-1"], "tolerance"),
        (["analyze"], "required"),
        (["frobnicate"], "invalid choice"),
        (["poses", "to-principal", str(model), "--input", str(bad_json)], "invalid JSON"),
        (["poses", "to-principal", str(model), "--input", str(bad_pose), "--no-symmetry"],
         r"poses[2]: rotation has determinant"),
        (["poses", "to-original", str(model), "--input", str(short), "--no-symmetry"],
         "poses[0]: needs cam_R_m2c"),
        (["poses", "to-principal", str(model), "--input", str(bad_pose), "--obj-id", "3"],
         "no record has obj_id 3"),
    ]
    for args, message in cases:
        code, _out, err = run(*args)
        assert code == 2, (args, err)
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert message in err, (message, err)


def test_npy_rows_and_a_reference_in_the_cli(tmp_path):
    v, f = shapes.prism(6)
    model = write_mesh(v * 20 + [5, 6, 7], f, tmp_path / "obj_000003", "ply")
    recs = pose_records(30, obj_id=3)
    rows = np.array([r["cam_R_m2c"] + r["cam_t_m2c"] for r in recs])
    np.save(tmp_path / "rows.npy", rows)
    (tmp_path / "recs.json").write_text(json.dumps(recs))
    reference = Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix().reshape(9)
    ref_text = ",".join(f"{x:.17g}" for x in reference)
    for name, out in (("rows.npy", "out.npy"), ("recs.json", "out.json")):
        assert main(["poses", "canonicalize", str(model), "--input", str(tmp_path / name), "--output",
                     str(tmp_path / out), "--reference", ref_text]) == 0
    got = np.load(tmp_path / "out.npy")
    want = json.loads((tmp_path / "out.json").read_text())
    assert got.shape == (30, 14)
    np.testing.assert_allclose(got[:, :9], [w["cam_R_m2c"] for w in want], atol=1e-12)
    assert got[:, 12].astype(int).tolist() == [w["sym_index"] for w in want]
    plain = pimech.convert(pimech.analyze(model), "canonicalize", rows[:, :9].reshape(-1, 3, 3), rows[:, 9:])
    assert (got[:, 12].astype(int) != plain.sym_index).any()  # the reference changed the choice
    for args, message in ((["--reference", "1,0,0"], "--reference: must be 9 numbers"),
                          (["--output", str(tmp_path / "x.json")], "--output: a npy input is written as rows")):
        code, _, err = run("poses", "canonicalize", str(model), "--input", str(tmp_path / "rows.npy"),
                           "--output", str(tmp_path / "y.npy"), *args)
        assert code == 2 and err.count("\n") == 1 and message in err, err


def test_canonicalize_command(tmp_path):
    v, f = shapes.prism(6)
    model = write_mesh(v * 20 + [5, 6, 7], f, tmp_path / "obj_000003", "ply")
    src = tmp_path / "scene_gt.json"
    src.write_text(json.dumps({"1": pose_records(4, obj_id=3)}))
    out = tmp_path / "canon.json"
    assert main(["poses", "canonicalize", str(model), "--input", str(src), "--output", str(out)]) == 0
    data = json.loads(out.read_text())
    assert list(data) == ["1"] and len(data["1"]) == 4
    rec = data["1"][0]
    assert {"cam_R_m2c", "cam_t_m2c", "obj_id", "note", "sym_index", "sym_angle_deg"} <= set(rec)
    out_m = tmp_path / "canon_model.json"
    assert main(["poses", "canonicalize", str(model), "--input", str(src), "--output", str(out_m),
                 "--frame", "model"]) == 0
    report = pimech.analyze(model)
    v_model = v * 20 + [5, 6, 7]
    for given, pa, mod in zip(pose_records(4, obj_id=3), data["1"], json.loads(out_m.read_text())["1"],
                              strict=True):
        r0, t0 = np.reshape(given["cam_R_m2c"], (3, 3)), np.asarray(given["cam_t_m2c"])
        r_m, t_m = np.reshape(mod["cam_R_m2c"], (3, 3)), np.asarray(mod["cam_t_m2c"])
        r_pa, t_pa = np.reshape(pa["cam_R_m2c"], (3, 3)), np.asarray(pa["cam_t_m2c"])
        seen = v_model @ r0.T + t0
        # The model-frame label places the model's own vertices on the same surface ...
        assert cKDTree(seen).query(v_model @ r_m.T + t_m)[0].max() < 1e-6 * report.diameter
        # ... and is the PA-frame canonical label expressed back in the model frame.
        np.testing.assert_allclose(r_m, r_pa @ report.rotation.T, atol=1e-9)
        np.testing.assert_allclose(t_m, t_pa - r_m @ report.origin, atol=1e-8)
        assert mod["sym_index"] == pa["sym_index"]


def test_models_info_command(tmp_path):
    folder = tmp_path / "models"
    folder.mkdir()
    write_mesh(*shapes.box(10, 20, 30), folder / "obj_000001", "ply")
    write_mesh(*shapes.cylinder(5, 20), folder / "obj_000002", "ply")
    write_mesh(*shapes.asymmetric(), folder / "obj_000010", "obj")
    (folder / "readme.txt").write_text("not a model")
    out = tmp_path / "models_info.json"
    code, _, err = run("models-info", str(folder), "--output", str(out))
    assert code == 0, err
    info = json.loads(out.read_text())
    assert sorted(info, key=int) == ["1", "2", "10"]
    assert info["1"]["diameter"] == pytest.approx(np.sqrt(10**2 + 20**2 + 30**2))
    assert info["1"]["size_z"] == pytest.approx(30) and info["1"]["min_x"] == pytest.approx(-5)
    assert len(info["1"]["symmetries_discrete"]) == 3
    assert len(info["2"]["symmetries_continuous"]) == 1
    assert len(info["2"]["symmetries_discrete"]) == 1
    assert "symmetries_discrete" not in info["10"] and "symmetries_continuous" not in info["10"]
    code, _, err = run("models-info", str(tmp_path / "nowhere"))
    assert code == 2 and "is not a folder" in err


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_every_bad_file_is_one_line_exit_2(tmp_path, capsys, name):
    data, message = BAD_FILES[name]
    path = tmp_path / name
    path.write_bytes(data)
    assert main(["analyze", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and message in err


@pytest.mark.timeout(60)
def test_non_regular_and_hostile_inputs_exit_2(model, tmp_path):
    import os

    fifo = tmp_path / "pipe.ply"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.ply"
    zero.symlink_to("/dev/zero")
    (tmp_path / "models").mkdir()
    os.mkfifo(tmp_path / "models" / "obj_000001.ply")
    listed = tmp_path / "list_id.json"
    listed.write_text(json.dumps([{"cam_R_m2c": np.eye(3).reshape(9).tolist(), "cam_t_m2c": [0, 0, 1],
                                   "obj_id": [1]}]))
    fifo_table = tmp_path / "poses.arrow"
    os.mkfifo(fifo_table)
    nested = tmp_path / "nested.json"
    nested.write_text("[" * 100_000 + "]" * 100_000)
    bools = tmp_path / "bools.json"
    bools.write_text(json.dumps([{"cam_R_m2c": [True, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 1]}]))
    cases = [
        (["analyze", str(fifo)], "a FIFO, not a regular file"),
        (["analyze", str(zero)], "a device, not a regular file"),
        (["models-info", str(tmp_path / "models")], "a FIFO, not a regular file"),
        (["poses", "to-principal", str(model), "--input", str(listed), "--no-symmetry"], "obj_id must be"),
        (["poses", "to-principal", str(model), "--input", str(nested), "--no-symmetry"], "nested too deeply"),
        (["poses", "to-principal", str(model), "--input", str(bools), "--no-symmetry"], "poses[0]: needs"),
        (["analyze", str(model), "--max-fold", "1000"], "--max-fold: must be in [2, 60]"),  # fields become flags
        (["analyze", str(model), "--angle-step-deg", "0.01"], "--angle-step-deg: must be in [1, 90]"),
        (["poses", "to-principal", str(model), "--input", str(fifo_table), "--output", str(tmp_path / "o.arrow"),
          "--no-symmetry"], "a FIFO, not a regular file"),
        (["serve", "--workers", "0"], "workers: Input should be greater than 0"),  # flags made from Settings
    ]
    for args, message in cases:
        code, _out, err = run(*args)
        assert code == 2, (args, err)
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert message in err, (message, err)


def test_serve_help_says_what_each_flag_sets_its_default_and_variable():
    from pimech_service.core.config import Settings

    code, out, err = run("serve", "--help")
    assert code == 0, err
    text = " ".join(out.split())  # argparse wraps its lines
    for name, field in Settings.model_fields.items():
        listed = getattr(field.annotation, "__origin__", None) is list  # a repeatable flag, in the singular
        flag = "--" + (name.removesuffix("s") if listed else name).replace("_", "-")
        variable = f"PIMECH_{name.upper()}"
        entry = text.split(f" {flag} {name.upper()} ", 1)
        assert len(entry) == 2, flag
        help_text = entry[1].split(" --", 1)[0]
        assert field.description and " ".join(field.description.split()) in help_text, flag
        if listed:
            assert help_text.rstrip().endswith(f"({variable})"), help_text
        else:
            assert "(default " in help_text and help_text.rstrip().endswith(f"; {variable})"), help_text
    assert "(default 256; PIMECH_MAX_UPLOAD_MB)" in text and "(default none; PIMECH_CACHE_MAX_AGE_DAYS)" in text


def test_light_commands_load_no_analysis_engine(tmp_path, model):
    """Every ``--help`` loads neither numpy nor pydantic (its flags come from light tables), ``token``
    and ``poses`` on a cached report load neither Open3D, trimesh, plotly nor numba, and a cached
    report is found by its file without parsing the model."""
    probe = ("import sys, runpy; watched = set(sys.argv[1].split(',')); sys.argv = ['pimech', *sys.argv[2:]]\n"
             "try:\n    runpy.run_module('pimech.cli', run_name='__main__')\n"
             "except SystemExit:\n    pass\n"
             "heavy = sorted({m.split('.')[0] for m in sys.modules} & watched)\n"
             "sys.stderr.write('LOADED ' + ','.join(heavy) + '\\n')\n")
    engine = "open3d,trimesh,plotly,numba"
    cache = f"sqlite:///{tmp_path / 'c.sqlite3'}"
    poses = tmp_path / "one.json"
    poses.write_text('[{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]}]')
    first = run("poses", "to-principal", str(model), "--input", str(poses), "--cache", cache)
    assert first[0] == 0, first[2]
    helps = [["--help"], *([name, "--help"] for name in COMMANDS), ["poses", "canonicalize", "--help"],
             ["bop", "convert", "--help"], ["bop", "audit", "--help"], ["token", "list", "--help"]]
    runs = [(f"{engine},numpy,scipy,pydantic", args) for args in helps] + [
        (engine, ["token", "list", "--tokens-file", str(tmp_path / "none")]),
        (engine, ["poses", "to-principal", str(model), "--input", str(poses), "--cache", cache])]
    for modules, args in runs:
        proc = subprocess.run([sys.executable, "-c", probe, modules, *args], capture_output=True, text=True,
                              timeout=60)
        loaded = proc.stderr.strip().splitlines()[-1]
        assert loaded.strip() == "LOADED", (args, loaded)
        if args[0] == "poses" and "--help" not in args:
            assert proc.stdout == first[1]  # the same answer as the call that analysed
