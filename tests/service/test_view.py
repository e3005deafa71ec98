"""The report page and /docs in a real headless browser (Debian's chromium driven by
Playwright through ``executable_path``), served by a real uvicorn; the --html file
opened from disk; the preview geometry."""

from __future__ import annotations

import os
import subprocess
import sys

import httpx
import numpy as np
import pytest

import pimech
from pimech.preview import PREVIEW_FACES, preview, read_preview
from pimech.view import AXIS_COLOURS
from tests.support import shapes
from tests.support.browser import PAGE_TIMEOUT_MS, open_page
from tests.support.png import pixel_stats
from tests.support.servers import ROOT, Server, ply_bytes, problem

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def objects(server: Server):
    v, f = shapes.prism(6)
    d6 = httpx.post(server.url + "/v1/objects", content=ply_bytes(v * 30, f), headers={"content-type": "model/ply"},
                    timeout=60).json()
    import trimesh

    v, f = shapes.asymmetric()
    while len(f) < 2 * PREVIEW_FACES:  # big enough to be decimated for the preview
        v, f = trimesh.remesh.subdivide(v, f)
    c1 = httpx.post(server.url + "/v1/objects", content=ply_bytes(v * 10, f), headers={"content-type": "model/ply"},
                    timeout=120).json()
    assert d6["symmetry"]["group"] == "D6" and c1["symmetry"]["group"] == "C1"
    return {"D6": d6, "C1": c1}


def settled(page) -> None:
    """Wait until the page has nothing left to do that could still fail: every resource of the
    document loaded (its load event fired) and two frames painted since (the charts' and viewers'
    first draws)."""
    page.wait_for_function("document.readyState === 'complete'", timeout=PAGE_TIMEOUT_MS)
    page.evaluate("() => new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done)))")


def check_report_page(browser, page, errors, outside, report, tmp_path, name):
    page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
    assert page.get_attribute("body", "data-ready") == "true", page.inner_text("#status")
    settled(page)
    assert errors == [] and outside == []
    assert page.inner_text("#group") == report["symmetry"]["group"]
    tested = [a for a in report["symmetry"]["axes"] if a.get("profile")]
    assert page.locator("#chart-list .chart").count() == len(tested) >= 3
    assert page.locator("#chart-list .chart .main-svg").count() >= len(tested)  # each drawn by Plotly
    shot = page.locator("#model-view").screenshot(path=str(tmp_path / f"{name}.png"))
    stats = pixel_stats(browser, shot, list(AXIS_COLOURS), tolerance=45)
    assert stats["std"] > 5, "the 3D view is blank"
    assert all(share > 2e-4 for share in stats["shares"]), stats  # the red, green and blue PA axes are drawn
    return shot


@pytest.mark.parametrize("group", ["D6", "C1"])
def test_report_page_in_a_browser(browser, server: Server, objects, group, tmp_path):
    report = objects[group]
    page, errors, outside = open_page(browser, f"{server.url}/v1/objects/{report['object_id']}/view",
                                      (server.url, "data:", "blob:"))
    try:
        check_report_page(browser, page, errors, outside, report, tmp_path, group)
        if group == "D6":
            full = page.screenshot(full_page=True)
            (tmp_path / "page.png").write_bytes(full)
            if os.environ.get("PIMECH_UPDATE_SCREENSHOT"):
                (ROOT / "docs" / "report-page.png").write_bytes(full)
            assert "6" in page.inner_text("#chart-list")
        links = {a: page.get_attribute(f"#{a}", "href") for a in ("report-link", "bop-link")}
        assert httpx.get(server.url + links["report-link"]).json()["object_id"] == report["object_id"]
        bop = httpx.get(server.url + links["bop-link"]).json()
        assert bop["diameter"] == pytest.approx(report["diameter"])
        assert len(bop.get("symmetries_discrete", [])) == len(report["bop"]["symmetries_discrete"])
    finally:
        page.close()


def test_html_file_from_disk(browser, tmp_path):
    v, f = shapes.prism(6)
    from tests.support.formats import write_mesh

    # A file name that opens an HTML comment and a script: embedded as data, it must stay data.
    model = write_mesh(v * 30 + [5, 6, 7], f, tmp_path / "obj_000001<!--<script>", "ply")
    out = tmp_path / "report.html"
    proc = subprocess.run([sys.executable, "-m", "pimech.cli", "analyze", str(model), "--html", str(out),
                           "--json", "--cache", "off"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    import json

    report = json.loads(proc.stdout)
    data_block = out.read_text().split('id="pimech-data">', 1)[1].split("</script>", 1)[0]
    assert "<" not in data_block
    page, errors, outside = open_page(browser, out.as_uri(), ("file:", "data:", "blob:"))
    try:
        check_report_page(browser, page, errors, outside, report, tmp_path, "file")
    finally:
        page.close()
    assert out.stat().st_size < 6_000_000


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_api_docs_work_offline(browser, server: Server, path):
    page, errors, outside = open_page(browser, server.url + path, (server.url, "data:", "blob:"))
    try:
        # An operation, rendered: Swagger UI's blocks, ReDoc's headings.
        selector = ".opblock-summary" if path == "/docs" else "h2:has-text('Create Object')"
        page.locator(selector).first.wait_for(timeout=PAGE_TIMEOUT_MS)
        settled(page)
        assert errors == [] and outside == []
        if path == "/docs":
            assert page.locator(".opblock").count() >= 8
    finally:
        page.close()


def test_preview_is_small_and_in_the_pa_frame(server: Server, objects):
    for group, report in objects.items():
        oid = report["object_id"]
        r = httpx.get(f"{server.url}/v1/objects/{oid}/preview", params={"format": "ply"})
        assert r.status_code == 200 and r.headers["content-type"] == "model/ply"
        v, f = read_preview(r.content)
        assert f is not None and len(f) <= PREVIEW_FACES
        mesh = pimech.analyze((v, f), symmetry=False)
        # Its centroid at the PA origin and its principal axes along x, y, z.
        assert np.linalg.norm(mesh.centroid) < 0.01 * report["diameter"]
        if group == "C1":
            assert len(f) < report["n_faces"]  # decimated
            np.testing.assert_allclose(np.abs(mesh.rotation), np.eye(3), atol=0.05)
        glb = httpx.get(f"{server.url}/v1/objects/{oid}/preview")
        assert glb.headers["content-type"] == "model/gltf-binary"
        g = pimech.load(glb.content, format="glb")
        assert g.faces.shape[0] == len(f)


def _area(v, f):
    return 0.5 * float(np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


REAL_PART = ROOT.parent / "shared" / "realdata" / "tless" / "obj_11.stl"


@pytest.mark.parametrize("name", ["cone", "asymmetric", "real part"])
def test_preview_keeps_the_surface(name):
    """Decimated, the preview keeps the area and the centroid: also on a subdivided
    cone (which stalls quadric edge collapse) and on a CAD part's thin triangles
    (which vertex clustering alone folds into ~10 % of spurious area)."""
    import trimesh

    if name == "real part":
        if not REAL_PART.is_file():
            pytest.skip(f"no real model at {REAL_PART}")
        geometry = pimech.load(REAL_PART)
    else:
        v, f = shapes.cone() if name == "cone" else shapes.asymmetric()
        while len(f) < 3 * PREVIEW_FACES:
            v, f = trimesh.remesh.subdivide(v, f)
        geometry = pimech.load((v, f))
    report = pimech.analyze(geometry, symmetry=False)
    v, f = read_preview(preview(geometry, report))
    assert f is not None and len(f) <= PREVIEW_FACES < len(geometry.faces)
    full = (geometry.vertices - report.origin) @ report.rotation
    # Edge collapse alone (the real part) keeps the area closely; clustering,
    # which thins the large subdivided shapes first or finishes the cone, adds a little.
    bound = {"real part": 0.001, "asymmetric": 0.01, "cone": 0.02}[name]
    assert abs(_area(v, f) / _area(full, geometry.faces) - 1) < bound
    assert np.linalg.norm(pimech.analyze((v, f), symmetry=False).centroid) < 0.005 * report.diameter


def test_unknown_object_pages_are_problems(server: Server):
    missing = "f" * 32
    for path in ("view", "preview", "bop"):
        problem(httpx.get(f"{server.url}/v1/objects/{missing}/{path}"), 404)


def test_a_point_cloud_preview_is_points(server: Server):
    pts = np.random.default_rng(3).normal(size=(50_000, 3)) * [1, 2, 3]
    r = httpx.post(server.url + "/v1/objects", json={"points": pts.tolist()}, timeout=120)
    assert r.status_code == 201
    v, f = read_preview(httpx.get(f"{server.url}/v1/objects/{r.json()['object_id']}/preview",
                                  params={"format": "ply"}).content)
    assert f is None and len(v) <= 20_000
    assert np.abs(v.mean(axis=0)).max() < 0.05 * r.json()["diameter"]


def test_a_persons_choice_on_the_report_page(browser, server: Server, tmp_path):
    """A flagged model's page offers its groups; the chosen one is posted with the model file as given symmetries."""
    from tests.support import corpus
    from tests.support.formats import write_mesh

    mug = next(f for f in corpus.FAMILIES if f.name == "mug")
    v, f = corpus.Sample(mug, 0, 1.0, "mesh").shape()
    model = write_mesh(v, f, tmp_path / "mug", "ply")
    report = httpx.post(server.url + "/v1/objects", content=model.read_bytes(),
                        headers={"content-type": "model/ply"}, timeout=120).json()
    assert report["symmetry"]["group"] == "C1" and report["symmetry"]["review"]
    page, errors, outside = open_page(browser, f"{server.url}/v1/objects/{report['object_id']}/view",
                                      (server.url, "data:", "blob:"))
    try:
        page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
        assert page.is_visible("#review-flag") and page.is_visible("#decide")
        assert page.locator("#choices button[data-group]").count() == 1 + len(report["symmetry"]["alternatives"])
        page.click("#choices button[data-group='C_inf']")
        page.set_input_files("#model-file", str(model))
        with page.expect_navigation(timeout=PAGE_TIMEOUT_MS):
            page.click("#apply-choice")
        page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
        assert page.inner_text("#group") == "C_inf"
        assert "given" in page.inner_text("#summary") and not page.is_visible("#review-flag")
        assert errors == [] and outside == []
    finally:
        page.close()
