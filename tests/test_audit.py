"""`pimech bop audit`: a published models_info.json re-measured on its models."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pimech.datasets.audit import read_models_info
from tests.support import shapes
from tests.support.browser import PAGE_TIMEOUT_MS, choose_and_save, open_page, pressed_entries
from tests.support.formats import write_mesh


def half_turn(axis: int, point=(0.0, 0.0, 0.0)) -> list[float]:
    """The BOP 4x4 transform of a half-turn about a coordinate axis through ``point``."""
    r = -np.eye(3)
    r[axis, axis] = 1.0
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = np.asarray(point) - r @ np.asarray(point)
    return m.reshape(16).tolist()


D2 = {"symmetries_discrete": [half_turn(0), half_turn(1), half_turn(2)]}


def dataset(tmp: Path) -> Path:
    """Three objects: a box published D2 (right), a box with a block on top published D2 (only its
    2-fold about z holds: C2), and a cylinder published with no symmetry (its C_inf is missing)."""
    models = tmp / "ds" / "models"
    models.mkdir(parents=True)
    write_mesh(*shapes.box(60.0, 40.0, 20.0), models / "obj_000001", "ply")
    topped = shapes.with_parts(shapes.box(60.0, 40.0, 20.0), shapes.block((20.0, 14.0, 12.0), (0.0, 0.0, 15.9)))
    write_mesh(*topped, models / "obj_000002", "ply")
    v, f = shapes.cylinder(15.0, 50.0, 96)
    write_mesh(v + [4.0, -2.0, 7.0], f, models / "obj_000003", "ply")
    info = {"1": {**D2, "diameter": 74.8}, "2": D2, "3": {"diameter": 55.0}}
    (models / "models_info.json").write_text(json.dumps(info))
    return tmp / "ds"


def run(*args: str, cwd: Path | None = None):
    proc = subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True, cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def audited(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("audit")
    ds = dataset(tmp)
    before = {p: p.stat().st_mtime_ns for p in ds.rglob("*")}
    code, out, err = run("bop", "audit", str(ds), "--out", str(tmp / "audit.json"), "--html", str(tmp / "audit.html"),
                         "--cache", "off", "--jobs", "1")
    assert {p: p.stat().st_mtime_ns for p in ds.rglob("*")} == before  # nothing written inside the input
    return tmp, ds, code, out, err


def test_verdicts_of_a_built_dataset(audited):
    tmp, _, code, _, err = audited
    assert code == 0, err  # a disagreement is a finding, not an error
    doc = json.loads((tmp / "audit.json").read_text())
    objects = doc["objects"]
    assert objects["1"]["verdict"] == "agrees" and objects["1"]["published"] == "D2"
    assert objects["1"]["detected"]["group"] == "D2"
    assert all(e["holds"] and e["margin"] > 0 for e in objects["1"]["elements"])
    # The topped box: the half-turn about z holds, the flips about x and y do not.
    topped = objects["2"]
    assert topped["verdict"] == "published_fails" and topped["published"] == "D2"
    holds = [e["holds"] for e in topped["elements"]]
    assert holds == [False, False, True], topped["elements"]
    assert topped["detected"]["group"] == "C2"
    assert {"element", "holds", "margin", "outside", "mean"} <= set(topped["elements"][0])
    # The cylinder: published without symmetry, detected D_inf (a closed cylinder flips too).
    cylinder = objects["3"]
    assert cylinder["verdict"] == "published_misses" and cylinder["published"] == "C1"
    assert cylinder["detected"]["group"] == "D_inf" and cylinder["elements"] == []
    assert doc["counts"] == {"published_fails": 1, "published_misses": 1, "agrees": 1, "review": 0}
    assert "3 objects audited" in err and "1 published_fails" in err


def test_the_page_offers_the_published_group(audited):
    tmp, *_ = audited
    page = (tmp / "audit.html").read_text()
    payload = page.split('<script type="application/json" id="pimech-data">')[1].split("</script>")[0]
    entries = json.loads(payload)["models"]
    assert [e["key"] for e in entries] == ["2", "3"]  # the disagreements only
    topped = entries[0]
    kinds = {c["group"]: c["kind"] for c in topped["choices"]}
    assert kinds["C2"] == "reported" and kinds["D2"] == "published"


def test_strict_and_the_other_inputs(audited, tmp_path):
    _, ds, *_ = audited
    models = ds / "models"
    code, out, err = run("bop", "audit", "--models-info", str(models / "models_info.json"), "--cache", "off",
                         "--jobs", "1", "--strict")
    assert code == 1 and json.loads(out)["counts"]["agrees"] == 1, err
    for args, message in ((["bop", "audit"], "give a DATASET_DIR or --models-info"),
                          (["bop", "audit", str(ds), "--models-info", "x.json"], "one of them"),
                          (["bop", "audit", str(tmp_path)], "cannot read")):
        code, _, err = run(*args, "--cache", "off")
        assert code == 2 and err.count("\n") == 1 and message in err, err


def test_a_models_info_keyed_by_names_is_refused(tmp_path):
    (tmp_path / "models_info.json").write_text(json.dumps({"bolt": D2}))
    with pytest.raises(Exception, match="is not an obj id"):
        read_models_info(tmp_path / "models_info.json")


def test_the_published_choice_saved_in_a_browser_feeds_symmetries(audited, browser, tmp_path):
    tmp, ds, *_ = audited
    page, errors, outside = open_page(browser, (tmp / "audit.html").as_uri(), ("file:", "data:", "blob:"))
    try:
        page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
        assert page.get_attribute("body", "data-ready") == "true" and errors == [] and outside == []
        saved = choose_and_save(page, "2", "D2", tmp_path / "choices.json")
        pressed = pressed_entries(page)
    finally:
        page.close()
    assert json.loads(saved.read_text()) == pressed  # every model's pressed choice, the person's for "2"
    model = ds / "models" / "obj_000002.ply"
    code, out, err = run("analyze", str(model), "--json", "--cache", "off", "--symmetries", str(saved))
    assert code == 0, err
    sym = json.loads(out)["symmetry"]
    assert (sym["group"], sym["source"]) == ("D2", "given")
    assert [g["holds"] for g in sym["given"]] == [False, False, True]  # the published flips still fail
