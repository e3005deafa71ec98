"""Real T-LESS and ITODD models with published symmetry annotations.

They are read from ``../shared/realdata`` (beside the checkout, as in CI) and
never copied into the project; without that folder the tests are skipped.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pimech
from pimech.rotations import rotation_angle, rotation_axis
from pimech.symmetry import can_contain
from pimech.symmetry.given import GivenSymmetries
from pimech.symmetry.oracle import SurfaceOracle
from pimech.symmetry.rule import Rule

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
ANNOTATIONS = json.loads((REALDATA / "annotations.json").read_text()) if REALDATA.is_dir() else {}
pytestmark = pytest.mark.skipif(not ANNOTATIONS, reason=f"no real models at {REALDATA}")

@pytest.fixture(scope="module")
def reports():
    return {}


def report_of(name, reports):
    if name not in reports:
        reports[name] = pimech.analyze(REALDATA / name)
    return reports[name]


def main_axis(entry):
    """The main axis of a BOP symmetry entry (model frame): the continuous one, or the smallest turn's."""
    if entry["symmetries_continuous"]:
        return np.asarray(entry["symmetries_continuous"][0]["axis"], float)
    rotations = [np.asarray(m).reshape(4, 4)[:3, :3] for m in entry["symmetries_discrete"]]
    return rotation_axis(min(rotations, key=rotation_angle))


@pytest.mark.parametrize("name", sorted(ANNOTATIONS))
def test_resolved_as_annotated(name, reports):
    """The group is the annotated one, or the model is flagged for review with
    the annotated group offered (and then the reported group is a subgroup:
    the conservative one); the annotated group's main axis is where annotated."""
    want = ANNOTATIONS[name]["group"]
    sym = report_of(name, reports).symmetry
    offered = {a["group"]: a["symmetries"] for a in sym.alternatives}
    assert sym.name == want or (sym.review and want in offered), (sym.name, sym.reason)
    assert can_contain(want, sym.name)  # no over-claim, flagged or not
    if want == "C1":
        return
    entry = report_of(name, reports).bop_symmetries() if sym.name == want else offered[want]
    annotated = np.asarray(ANNOTATIONS[name]["axis_model_frame"], float)
    assert np.degrees(np.arccos(min(1.0, abs(float(main_axis(entry) @ annotated))))) < 1.0


@pytest.mark.parametrize("name", sorted(ANNOTATIONS))
def test_claimed_symmetries_hold(name, reports):
    """Each exported BOP transform maps the model onto itself by the rule's own
    standard, re-measured here on an independent sample set."""
    report = report_of(name, reports)
    geometry = pimech.load(REALDATA / name)
    oracle = SurfaceOracle(geometry, report.centroid)
    rule = Rule.for_model(0.02, 0.15, report.diameter)
    motions = GivenSymmetries.from_entry(report.to_dict()["bop"]).motions(report.centroid)
    for rot, cen in motions:
        stats = rule.statistics(oracle.deviations(rot[None], cen[None], "refine"))
        assert stats.mean[0] <= 0.01 * report.diameter
        assert stats.outside[0] <= 0.15 + 0.02  # the refine set has 1000 samples: ±1.1 % at 15 %


@pytest.mark.parametrize("name, axis_point", [("tless/obj_25.stl", (-4.6, None)),
                                              ("itodd/obj_02.stl", (None, 5.3))])
def test_axis_position_off_the_centre(name, axis_point, reports):
    """Axes that miss the bounding-box centre (and the centroid) are found where annotated:
    the PA origin, or for a flagged model the fixed point of the annotated group offered."""
    report = report_of(name, reports)
    origin = report.origin
    offered = {a["group"]: a["symmetries"] for a in report.symmetry.alternatives}
    want = ANNOTATIONS[name]["group"]
    if report.symmetry.name != want:
        t = [np.asarray(m).reshape(4, 4) for m in offered[want]["symmetries_discrete"]]
        a = np.concatenate([np.eye(3) - m[:3, :3] for m in t])
        b = np.concatenate([m[:3, 3] - (np.eye(3) - m[:3, :3]) @ report.centroid for m in t])
        origin = report.centroid + np.linalg.lstsq(a, b, rcond=1e-10)[0]
    for k, want in enumerate(axis_point):
        if want is not None:
            assert abs(origin[k] - want) < 0.005 * report.diameter
    assert np.linalg.norm(report.centroid[:2] - origin[:2]) > 0.001 * report.diameter


def test_resolved_count_and_review_rate(reports):
    """Every model resolved; the close calls flagged are the ones whose details matter (3 of 15 today)."""
    syms = {n: report_of(n, reports).symmetry for n in ANNOTATIONS}
    resolved = sum(s.name == a["group"] or a["group"] in [x["group"] for x in s.alternatives]
                   for s, a in zip(syms.values(), ANNOTATIONS.values(), strict=True))
    assert resolved == len(ANNOTATIONS)
    assert sum(s.review for s in syms.values()) <= 4
