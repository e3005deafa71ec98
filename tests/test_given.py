"""Symmetries given by a person (BOP / DOPE JSON) instead of detected ones."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pimech
from pimech.symmetry.given import GivenSymmetries
from tests.support import shapes
from tests.support.formats import write_mesh

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def moved_prism():
    q, d = shapes.random_motion(8, shift=100.0)
    return shapes.moved(shapes.prism(6), q, d)


def test_detected_bop_entry_given_back_gives_the_same_group_and_frame():
    shape = moved_prism()
    detected = pimech.analyze(shape)
    entry = detected.to_dict()["bop"]
    given = pimech.analyze(shape, symmetries=entry)
    assert given.symmetry.source == "given" and detected.symmetry.source == "detected"
    assert given.symmetry.name == "D6"
    np.testing.assert_allclose(given.origin, detected.origin, atol=1e-6 * detected.diameter)
    # The frames agree up to an element of the group: the PA-frame vertex sets coincide.
    from scipy.spatial import cKDTree

    a = detected.model_to_principal_points(shape[0])
    b = given.model_to_principal_points(shape[0])
    assert cKDTree(a).query(b)[0].max() < 1e-6 * detected.diameter
    assert all(g["holds"] for g in given.symmetry.given)
    assert given.object_id != detected.object_id  # the id covers the given set


def test_a_subgroup_can_be_given_and_a_wrong_element_is_measured():
    shape = moved_prism()
    full = pimech.analyze(shape).to_dict()["bop"]["symmetries_discrete"]
    r = pimech.analyze(shape)
    # Only the half-turn about the main axis: C2.
    half_turn = next(m for m in full if abs(np.trace(np.reshape(m, (4, 4))[:3, :3]) + 1) < 1e-6
                     and abs(np.reshape(m, (4, 4))[:3, :3] @ (r.rotation[:, 2]) @ r.rotation[:, 2] - 1) < 1e-6)
    c2 = pimech.analyze(shape, symmetries={"symmetries_discrete": [half_turn]})
    assert c2.symmetry.name == "C2"
    # A quarter turn about the main axis is not a symmetry of a hexagonal prism.
    from pimech.rotations import axis_angle

    quarter = np.eye(4)
    quarter[:3, :3] = axis_angle(r.rotation[:, 2], np.pi / 2)
    quarter[:3, 3] = r.origin - quarter[:3, :3] @ r.origin
    wrong = pimech.analyze(shape, symmetries={"symmetries_discrete": [quarter.reshape(16).tolist()]})
    assert wrong.symmetry.name == "C4" and not wrong.symmetry.given[0]["holds"]


def test_continuous_given_symmetry_with_offset():
    v, f = shapes.cylinder(5.0, 20.0)
    v = v + [30.0, -10.0, 7.0]
    report = pimech.analyze((v, f), symmetries={"symmetries_continuous": [{"axis": [0, 0, 2], "offset": [30, -10, 50]}],
                                                "symmetries_discrete": [[1, 0, 0, 0, 0, -1, 0, -20, 0, 0, -1, 14,
                                                                         0, 0, 0, 1]]})
    assert report.symmetry.name == "D_inf"
    np.testing.assert_allclose(report.origin, [30, -10, 7], atol=1e-9)
    assert all(g["holds"] for g in report.symmetry.given)


@pytest.mark.parametrize("entry, message", [
    ({"symmetries_discrete": [[1, 0, 0]]}, "16 numbers"),
    ({"symmetries_discrete": [[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}, "proper rotation"),
    ({"symmetries_continuous": [{"axis": [0, 0, 0]}]}, "non-zero axis"),
    ({"symmetries_continuous": [{"offset": [0, 0, 0]}]}, "axis"),
    ([1, 2], "must be an object"),
    ({"symmetries_discrete": [[np.cos(1.0), -np.sin(1.0), 0, 0, np.sin(1.0), np.cos(1.0), 0, 0, 0, 0, 1, 0,
                               0, 0, 0, 1]]}, "do not form a finite group"),
    ({"symmetries_discrete": [[-1, 0, 0, 2, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1],
                              [-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}, "no fixed point"),
    # Axes far from the model (1e200: overflowed frames; 1e300: a LinAlgError before), a wrong unit.
    ({"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [1e200, 1e200, 0]}]}, "beyond 1e\\+100"),
    ({"symmetries_discrete": [[-1, 0, 0, 1e300, 0, -1, 0, 1e300, 0, 0, 1, 0, 0, 0, 0, 1]]}, "beyond 1e\\+100"),
    ({"symmetries_continuous": [{"axis": [1e300, 1e300, 0], "offset": [0, 0, 0]}]}, "beyond 1e\\+100"),
    ({"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [1e20, 0, 0]}]}, "passes 1e\\+20 from the model"),
    ({"symmetries_discrete": [[-1, 0, 0, 30, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]}, "passes 15 from the model"),
    # A misspelt key or a whole mapping would otherwise mean "no symmetry" (C1), silently.
    ({"symmetries_discret": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]},
     "unknown key 'symmetries_discret' \\(did you mean 'symmetries_discrete'\\?\\)"),
    ({"1": {"symmetries_discrete": []}, "2": {}}, "a mapping of 2 entries"),
    ({"symmetries_continuous": [{"axis": [0, 0, 1], "ofset": [0, 0, 0]}]}, "unknown key 'ofset'"),
    ({"symmetries_discrete": [[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, float("nan")]]}, "not finite"),
    ({"symmetries_discrete": [[1, 0.1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]}, "3x3 part is not a rotation"),
    ({"symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]] * 1000}, "at most 240"),
])
def test_bad_given_symmetries(entry, message):
    with pytest.raises(pimech.OptionError, match=message):
        pimech.analyze(shapes.box(1, 2, 3), symmetries=entry)


def test_repeated_given_elements_are_measured_once():
    half_turn = [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    report = pimech.analyze(shapes.box(1, 2, 3), symmetries={"symmetries_discrete": [half_turn] * 200})
    assert report.symmetry.name == "C2" and len(report.symmetry.given) == 1


def run(*args):
    proc = subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def test_cli_symmetries_from_models_info_and_single_entry(tmp_path):
    shape = moved_prism()
    model = write_mesh(*shape, tmp_path / "obj_000005", "ply")
    entry = pimech.analyze(model).to_dict()["bop"]
    (tmp_path / "models_info.json").write_text(json.dumps({"5": entry, "6": {}}))
    (tmp_path / "model_info.json").write_text(json.dumps(entry))
    for args in (["--symmetries", str(tmp_path / "models_info.json")],
                 ["--symmetries", str(tmp_path / "models_info.json"), "--obj-id", "5"],
                 ["--symmetries", str(tmp_path / "model_info.json")]):
        code, out, err = run("analyze", str(model), "--json", *args)
        assert code == 0, err
        report = json.loads(out)
        assert report["symmetry"]["source"] == "given" and report["symmetry"]["group"] == "D6"
        assert err == ""
    # Entry 6 holds no symmetry: C1; an entry that does not hold is a warning on stderr.
    code, out, err = run("analyze", str(model), "--symmetries", str(tmp_path / "models_info.json"),
                         "--obj-id", "6")
    assert code == 0 and "C1" in out
    # A half-turn about the PA x axis, but through a point 0.3 diameters off the origin: it does not hold.
    report = pimech.analyze(model)
    x, y = report.rotation[:, 0], report.rotation[:, 1]
    r = np.eye(4)
    r[:3, :3] = 2 * np.outer(x, x) - np.eye(3)
    point = report.origin + 0.3 * report.diameter * y
    r[:3, 3] = point - r[:3, :3] @ point
    (tmp_path / "wrong.json").write_text(json.dumps({"symmetries_discrete": [r.reshape(16).tolist()]}))
    code, out, err = run("analyze", str(model), "--symmetries", str(tmp_path / "wrong.json"))
    assert code == 0 and "warning: symmetries_discrete[0] does not hold" in err
    for args, message in ((["--symmetries", str(tmp_path / "nothing.json")], "cannot read"),
                          (["--obj-id", "5"], "give --symmetries"),
                          (["--symmetries", str(tmp_path / "models_info.json"), "--obj-id", "9"], "no entry")):
        code, _, err = run("analyze", str(model), *args)
        assert code == 2 and err.count("\n") == 1 and message in err, err


def test_given_key_round_trips():
    g = GivenSymmetries.from_entry({"symmetries_continuous": [{"axis": [0, 0, 3], "offset": [1, 2, 3]}]})
    assert GivenSymmetries.from_key(g.key()) == g


def dope_model_info(report) -> dict:
    """DOPE's model_info.json for a hex screw: its 5 turns about the axis, and DOPE's own align_axes."""
    main = next(a for a in report.symmetry.axes if a.kind == "discrete" and a.fold == 6)
    axis = report.rotation @ main.axis  # PA frame to model frame
    turns = []
    for k in range(1, 6):
        r = np.eye(4)
        r[:3, :3] = Rotation.from_rotvec(axis * k * np.pi / 3).as_matrix()
        r[:3, 3] = report.origin - r[:3, :3] @ report.origin
        turns.append(r.reshape(16).tolist())
    return {"symmetries_discrete": turns, "align_axes": [{"object": axis.tolist()}, {"camera": [0, 0, 1]}]}


def test_dope_model_info_of_the_hex_screw_is_read_past_its_align_axes(tmp_path):
    screw = EXAMPLES / "obj_000001.ply"
    detected = pimech.analyze(screw)
    assert detected.symmetry.name == "C6"
    info = dope_model_info(detected)
    with pytest.warns(pimech.PimechWarning, match="ignored key 'align_axes'") as caught:
        report = pimech.analyze(screw, symmetries=info)
    assert len(caught) == 1
    assert report.symmetry.name == "C6" and report.symmetry.source == "given"
    assert all(g["holds"] for g in report.symmetry.given)
    # The key another tool wrote is not part of the set: the same object as without it.
    bare = {k: v for k, v in info.items() if k != "align_axes"}
    assert pimech.analyze(screw, symmetries=bare).object_id == report.object_id
    (tmp_path / "model_info.json").write_text(json.dumps(info))
    code, out, err = run("analyze", str(screw), "--symmetries", str(tmp_path / "model_info.json"))
    assert code == 0 and "C6" in out
    assert err.count("\n") == 1 and err.startswith("pimech: warning: ") and "'align_axes'" in err, err
    # A table of many entries that carry foreign keys warns once, with the count.
    (tmp_path / "models_info.json").write_text(json.dumps({"1": info, "2": {**info, "max_x": 3}, "3": {}}))
    with pytest.warns(pimech.PimechWarning) as caught:
        table = GivenSymmetries.table_from_file(tmp_path / "models_info.json")
    assert len(caught) == 1 and "'align_axes', 'max_x' (in 2 entries)" in str(caught[0].message)
    assert table["1"] == table["2"] and table["3"] == GivenSymmetries()


@pytest.mark.parametrize("entry, near", [
    ({"symmetries_discret": []}, "symmetries_discrete"),
    ({"Symmetries_Continuous": []}, "symmetries_continuous"),
    ({"symmetries_continuous": [{"axis": [0, 0, 1], "ofset": [0, 0, 0]}]}, "offset"),
    ({"symmetries_continuous": [{"axsi": [0, 0, 1]}]}, "axis"),
    ({"diamter": 3.0}, "diameter"),
])
def test_a_misspelt_key_is_still_refused(entry, near):
    with pytest.raises(pimech.OptionError, match=f"did you mean {near!r}"):
        GivenSymmetries.from_entry(entry)
