"""Symmetry you can trust: no silent over-claims, a review flag on close calls,
the conservative group by default, and a person's choice applied.

The labelled corpus (``tests.support.corpus``) holds kinds of objects with
the annotation people give them, as meshes, noisy clouds and scan-like
meshes, each moved rigidly at random: what must hold is a property of the
kind of object, not of one file.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

import pimech
from pimech.symmetry import can_contain
from pimech.symmetry.rule import prefer_subgroup
from tests.support import corpus, shapes
from tests.support.formats import write_mesh

FAMILIES = {f.name: f for f in corpus.FAMILIES}


def resolved(sym, want: str) -> bool:
    return sym.name == want or (sym.review and want in [a["group"] for a in sym.alternatives])


def moved_sample(sample: corpus.Sample, seed: int):
    q, d = shapes.random_motion(seed, shift=20.0 * sample.scale)
    shape = sample.shape(seed)
    if isinstance(shape, tuple):
        return shapes.moved(shape, q, d)
    return shape @ q.T + d


# Every family as a clean mesh in both proportions, and as a noisy cloud and a
# scan-like mesh in one; sizes from 1 to 30 model units across families.
CASES = [corpus.Sample(f, v, 1.0 if i % 2 else 30.0, "mesh") for i, f in enumerate(corpus.FAMILIES) for v in (0, 1)]
CASES += [corpus.Sample(f, 0, 1.0, rep) for f in corpus.FAMILIES for rep in ("cloud", "scan")]


@pytest.fixture(scope="session")
def corpus_cache(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A report cache every test worker shares: a corpus case is analysed once, whichever test
    asks first (the reports are those the analysis gives: the cache is keyed by object id)."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the one folder above every worker's own
    return f"sqlite:///{root / 'corpus-reports.sqlite3'}"


def corpus_case(sample: corpus.Sample, cache: str):
    """The report of one of :data:`CASES`, moved by its own motion."""
    return pimech.analyze(moved_sample(sample, CASES.index(sample)), cache=cache)


@pytest.mark.parametrize("sample", CASES, ids=[s.name for s in CASES])
def test_corpus_is_resolved_without_over_claims(sample, corpus_cache):
    sym = corpus_case(sample, corpus_cache).symmetry
    want = sample.family.group
    # Never more than the annotation, flagged or not: the reported group is the conservative one.
    assert can_contain(want, sym.name), (sym.name, sym.reason)
    assert resolved(sym, want), (sym.name, sym.reason, sym.alternatives)
    assert sym.review == bool(sym.alternatives)
    for alt in sym.alternatives:  # offered groups are larger, and ready to be given back
        assert alt["group"] != sym.name and can_contain(alt["group"], sym.name)
        assert set(alt["symmetries"]) == {"symmetries_discrete", "symmetries_continuous"}


def test_details_annotators_ignore_are_rarely_flagged(corpus_cache):
    """A flag on a detail that annotators ignore is a cost: at most a fifth of the detail kinds'
    models (the tool's review-rate target) are flagged, each kind as a mesh in both proportions,
    moved at random, and none of them loses the annotated group for good (it is offered). They are
    :data:`CASES`' meshes: analysed once for both tests."""
    samples = [s for s in CASES if s.family.role == "detail" and s.representation == "mesh"]
    assert len(samples) == 2 * sum(f.role == "detail" for f in corpus.FAMILIES)
    flagged = []
    for sample in samples:
        sym = corpus_case(sample, corpus_cache).symmetry
        assert resolved(sym, sample.family.group), (sample.name, sym.name, sym.reason)
        if sym.review:
            flagged.append(sample.name)
    assert len(flagged) <= 0.2 * len(samples), flagged


def test_the_mug_is_a_close_call():
    # Cylinder r 20, h 50, foot r 23, a box handle 8 x 6 x 26 on the side: C1, flagged, C_inf offered.
    sym = pimech.analyze(corpus.Sample(FAMILIES["mug"], 0, 1.0, "mesh").shape()).symmetry
    assert sym.name == "C1" and sym.review
    assert [a["group"] for a in sym.alternatives][:1] == ["C_inf"]
    assert "C_inf holds only if" in sym.reason and "C1 is reported" in sym.reason


@pytest.mark.parametrize("representation, scale", [("mesh", 1.0), ("cloud", 1.0), ("mesh", 10.0)])
def test_the_twisted_plate_is_c4(representation, scale):
    # A 12 x 12 x 30 bar with a 10 x 10 x 3 plate on top turned 20°: C4, never D4 silently.
    sample = corpus.Sample(FAMILIES["box_with_end_plate"], 0, scale, representation)
    sym = pimech.analyze(sample.shape()).symmetry
    assert sym.name == "C4", (sym.name, sym.reason)


def chain_is_nearest_first(sym) -> bool:
    """The offer is a chain: each group larger than the reported one, by element count, continuous last."""
    sizes = [(a["order"] is None, a["order"] or 0) for a in sym.alternatives]
    return sizes == sorted(sizes) and all(can_contain(a["group"], sym.name) for a in sym.alternatives)


@pytest.mark.parametrize("variant", [0, 1])
def test_a_near_square_block_offers_its_d2_before_d4(variant):
    # A foam block with sides 6-10 % apart, scanned: D2 (its annotation), or a subgroup with D2 on
    # offer, never only the D4 that its near-square sides almost pass.
    sample = corpus.Sample(FAMILIES["near_square_box"], variant, 1.0, "scan")
    sym = pimech.analyze(moved_sample(sample, 40 + variant)).symmetry
    assert can_contain("D2", sym.name), (sym.name, sym.reason)
    assert sym.name == "D2" or "D2" in [a["group"] for a in sym.alternatives], (sym.name, sym.alternatives)
    assert chain_is_nearest_first(sym), [a["group"] for a in sym.alternatives]


def test_every_offer_is_a_chain():
    # The mug and the end-plate bar, as scans: whatever is offered runs from the reported group up.
    for family in ("mug", "box_with_end_plate", "bottle_with_grip"):
        sym = pimech.analyze(moved_sample(corpus.Sample(FAMILIES[family], 0, 1.0, "scan"), 7)).symmetry
        assert sym.review and chain_is_nearest_first(sym), (family, [a["group"] for a in sym.alternatives])


def test_a_turned_part_whose_holes_come_in_pairs_is_not_a_silent_c2():
    # A shaft with a shoulder and four cross-drilled holes (each opens on both sides): its half-turn
    # is exact, C_inf holds up to holes all around. People annotate it C_inf: C2 may be reported
    # only flagged, with C_inf offered.
    r, h = 10.0, 40.0
    body = corpus._union(corpus._cyl(r, h), corpus._at(corpus._cyl(1.3 * r, 0.15 * h), (0, 0, -0.42 * h)))
    drills = [corpus._at(corpus._cyl(0.2 * r, 3 * r, 32), (0, 0, z * h), "zy", [angle, 90])
              for angle, z in ((0, -0.2), (50, 0.0), (110, 0.2), (160, 0.32))]
    part = corpus._minus(body, *drills)
    q, d = shapes.random_motion(11, shift=30.0)
    sym = pimech.analyze(shapes.moved((np.asarray(part.vertices), np.asarray(part.faces)), q, d)).symmetry
    assert resolved(sym, "C_inf"), (sym.name, sym.reason)
    assert can_contain("C_inf", sym.name) and chain_is_nearest_first(sym)


def test_a_scanned_can_is_d_inf():
    # A closed can scanned: 10-20k faces with vertex noise. Every fold passes as
    # well as the continuous test does; noise must not make one fold win.
    can = trimesh.creation.cylinder(radius=33.0, height=100.0, sections=96)
    for seed in (3, 4, 5):
        v, f = corpus.represent(can, "scan", seed=seed)
        assert 10_000 <= len(f) <= 20_000
        sym = pimech.analyze((v, f)).symmetry
        # D_inf, or C_inf with D_inf offered: a conservative group the geometry supports on its own,
        # never a fold that scan noise happened to pass (nothing on a can is 3-fold).
        offered = [a["group"] for a in sym.alternatives]
        assert sym.name == "D_inf" or (sym.name == "C_inf" and "D_inf" in offered), (seed, sym.name, sym.reason)


def test_exact_shapes_raise_no_flag():
    for shape, group in [(shapes.prism(6), "D6"), (shapes.box(), "D2"), (shapes.cylinder(), "D_inf"),
                         (shapes.cone(), "C_inf"), (shapes.pyramid(4), "C4"), (shapes.asymmetric(), "C1"),
                         (shapes.cube(), "O"), (shapes.icosahedron(), "I")]:
        sym = pimech.analyze(shape).symmetry
        assert (sym.name, sym.review, sym.alternatives) == (group, False, []), (group, sym.reason)


def test_every_axis_has_its_profile():
    for shape in (shapes.cube(), shapes.tetrahedron(), shapes.icosahedron(), shapes.sphere()):
        axes = pimech.analyze(shape).symmetry.axes
        assert axes and all(a.profile and len(a.profile["angles_deg"]) == len(a.profile["margin"]) for a in axes)


def test_a_subgroup_wins_only_on_clearly_better_evidence():
    distance = 1.0
    # A rim: its 5-fold rotation is exact, a generic one deviates by the spokes.
    assert prefer_subgroup([(np.inf, False, 0.3), (5.0, True, 0.001)], distance) == 1
    # A scanned can: noise made the 3-fold test "exact", its evidence is no better.
    assert prefer_subgroup([(np.inf, False, 0.17), (3.0, True, 0.16)], distance) == 0
    # Nothing exact: the largest.
    assert prefer_subgroup([(4.0, False, 0.2), (2.0, False, 0.1)], distance) == 0


def run_cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "pimech.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_a_persons_choice_is_one_override_away(tmp_path):
    v, f = corpus.Sample(FAMILIES["mug"], 0, 1.0, "mesh").shape()
    model = write_mesh(v, f, tmp_path / "mug", "ply")
    first = run_cli("analyze", model, "--json", "--cache", "off")
    assert first.returncode == 0, first.stderr
    sym = json.loads(first.stdout)["symmetry"]
    assert sym["group"] == "C1" and sym["review"]
    # Keyed by file stem (not an obj_NNNNNN name), as the review page saves it.
    overrides = tmp_path / "overrides.json"
    overrides.write_text(json.dumps({"mug": sym["alternatives"][0]["symmetries"]}))
    second = run_cli("analyze", model, "--json", "--cache", "off", "--symmetries", overrides)
    assert second.returncode == 0, second.stderr
    given = json.loads(second.stdout)["symmetry"]
    assert (given["group"], given["source"], given["review"]) == ("C_inf", "given", False)


def test_collections_say_which_models_need_review(tmp_path):
    models = tmp_path / "models"
    for number, (family, variant) in enumerate([("mug", 0), ("can_with_seam", 0)], start=1):
        v, f = corpus.Sample(FAMILIES[family], variant, 1.0, "mesh").shape()
        write_mesh(v, f, models / f"obj_{number:06d}", "ply")
    review = tmp_path / "review.json"
    out = run_cli("models-info", models, "--cache", "off", "--jobs", "1", "--review-out", review,
                  "--output", tmp_path / "models_info.json")
    assert out.returncode == 0, out.stderr  # a flag is not an error
    assert "1 models need review: obj_000001.ply (C1; or C_inf)" in out.stderr
    flagged = json.loads(review.read_text())
    assert [(m["obj_id"], m["group"], [a["group"] for a in m["alternatives"]]) for m in flagged] == \
        [(1, "C1", ["C_inf"])]
    info = json.loads((tmp_path / "models_info.json").read_text())
    assert set(info["1"]) == {"diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z"}  # plain BOP
    # The person's choice, by obj id, for that model only; the other is still detected.
    (tmp_path / "choice.json").write_text(json.dumps({"1": flagged[0]["alternatives"][0]["symmetries"]}))
    again = run_cli("models-info", models, "--cache", "off", "--jobs", "1", "--symmetries", tmp_path / "choice.json")
    assert again.returncode == 0, again.stderr
    assert "need review" not in again.stderr
    chosen = json.loads(again.stdout)
    assert chosen["1"]["symmetries_continuous"] and chosen["2"]["symmetries_continuous"]


def test_the_review_page_in_a_browser(browser, tmp_path):
    from tests.support.browser import PAGE_TIMEOUT_MS, choose_and_save, open_page, pressed_entries, save

    folder = tmp_path / "models"
    for name, family in [("mug", "mug"), ("plate", "box_with_end_plate"), ("obj_000003", "can_with_seam")]:
        v, f = corpus.Sample(FAMILIES[family], 0, 1.0, "mesh").shape()
        write_mesh(v, f, folder / name, "ply")
    page_file = tmp_path / "review.html"
    made = run_cli("review", folder, "--out", page_file, "--all", "--cache", "off", "--jobs", "1")
    assert made.returncode == 0, made.stderr
    assert "2 of 3 models flagged" in made.stdout
    page, errors, outside = open_page(browser, page_file.as_uri(), ("file:", "data:", "blob:"))
    try:
        page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
        assert page.get_attribute("body", "data-ready") == "true" and errors == [] and outside == []
        articles = page.locator("article[data-object-id]")
        assert articles.count() == 3
        assert articles.nth(2).get_attribute("data-key") == "3"  # unflagged last, keyed by obj id
        mug, can = page.locator("article[data-key='mug']"), page.locator("article[data-key='3']")
        reported = {key: a.locator("h2").inner_text().split(": ")[1].split(" ")[0]  # "name: group — review"
                    for key, a in (("mug", mug), ("3", can))}
        # Before any choice: the reported group is pressed, flagged or not, and it is what is saved;
        # a flagged model shows an alternative (dashed), which is not chosen by being shown.
        before = pressed_entries(page)
        for key, article in (("mug", mug), ("3", can)):
            assert article.get_attribute("data-chosen") == reported[key]
        assert mug.get_attribute("data-shown") != reported["mug"]
        assert mug.locator("button.look[aria-current='true']").get_attribute("data-group") == \
            mug.get_attribute("data-shown")
        assert json.loads(save(page, tmp_path / "before.json").read_text()) == before
        mug.locator(f"button.look[data-group='{reported['mug']}']").click()  # looking again chooses nothing
        assert mug.get_attribute("data-shown") == reported["mug"] and pressed_entries(page) == before
        assert page.inner_text("#decided").startswith("0 decided · 2 flagged left")
        saved = choose_and_save(page, "mug", "C_inf", tmp_path / "overrides.json")
        after = pressed_entries(page)
        assert page.inner_text("#decided").startswith("1 decided · 1 flagged left")
    finally:
        page.close()
    written = json.loads(saved.read_text())
    assert written == after and after["mug"] != before["mug"] and after["3"] == before["3"]
    again = run_cli("analyze", folder / "mug.ply", "--json", "--cache", "off", "--symmetries", saved)
    assert again.returncode == 0, again.stderr
    sym = json.loads(again.stdout)["symmetry"]
    assert (sym["group"], sym["source"]) == ("C_inf", "given")


def test_an_isotropic_cylinder_is_equivariant(tmp_path):
    # h = √3 r makes a closed cylinder isotropic as a solid; 256 sections. Its
    # PA-frame shape must not depend on how the file was placed, up to the
    # group: radius and |height| along the axis of every vertex agree.
    from scipy.spatial import cKDTree

    m = trimesh.creation.cylinder(radius=1.0, height=np.sqrt(3.0), sections=256)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    q, d = shapes.random_motion(2, shift=5.0)
    profiles = []
    for name, vertices in (("placed", v), ("moved", v @ q.T + d)):
        path = write_mesh(vertices, f, tmp_path / name, "ply")
        report = pimech.analyze(path)
        assert report.symmetry.name == "D_inf"
        pa = (pimech.load(path).vertices - report.origin) @ report.rotation
        axis = report.symmetry.continuous_axes[0]
        height = pa @ axis
        profiles.append(np.stack([np.linalg.norm(pa - np.outer(height, axis), axis=1), np.abs(height)], axis=1))
    assert cKDTree(profiles[0]).query(profiles[1])[0].max() < 1e-6 * report.diameter
