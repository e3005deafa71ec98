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
from pimech.symmetry.given import GivenSymmetries
from pimech.symmetry.oracle import SurfaceOracle
from pimech.symmetry.rule import Rule

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
ANNOTATIONS = json.loads((REALDATA / "annotations.json").read_text()) if REALDATA.is_dir() else {}
pytestmark = pytest.mark.skipif(not ANNOTATIONS, reason=f"no real models at {REALDATA}")

#: tless/obj_11 ("symmetric up to small details") and tless/obj_21 (annotated
#: asymmetric) deviate alike under their 2-fold rotation (15 % and 16 % of the
#: surface beyond 2 % of the diameter); the default rule puts obj_11 on the
#: line (margin ~0.01), so either verdict is accepted for it — nothing else.
ON_THE_LINE = {"tless/obj_11.stl": {"C2", "C1"}}


@pytest.fixture(scope="module")
def reports():
    return {}


def report_of(name, reports):
    if name not in reports:
        reports[name] = pimech.analyze(REALDATA / name)
    return reports[name]


@pytest.mark.parametrize("name", sorted(ANNOTATIONS))
def test_classified_as_annotated(name, reports):
    want = ANNOTATIONS[name]["group"]
    report = report_of(name, reports)
    assert report.symmetry.name in ON_THE_LINE.get(name, {want})
    if report.symmetry.name == "C1" or ANNOTATIONS[name]["axis_model_frame"] is None:
        return
    # The main axis lies along the annotated one (model frame).
    main = max((a for a in report.symmetry.axes if a.kind != "none"),
               key=lambda a: np.inf if a.kind == "continuous" else a.fold)
    axis = report.rotation @ main.axis
    annotated = np.asarray(ANNOTATIONS[name]["axis_model_frame"], float)
    assert np.degrees(np.arccos(min(1.0, abs(float(axis @ annotated))))) < 1.0
    assert main.margin > 0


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
    """Axes that miss the bounding-box centre (and the centroid) are found where annotated."""
    report = report_of(name, reports)
    origin = report.origin
    for k, want in enumerate(axis_point):
        if want is not None:
            assert abs(origin[k] - want) < 0.005 * report.diameter
    assert np.linalg.norm(report.centroid[:2] - origin[:2]) > 0.001 * report.diameter


def test_agreement_count(reports):
    agree = sum(report_of(n, reports).symmetry.name == a["group"] for n, a in ANNOTATIONS.items())
    assert agree >= len(ANNOTATIONS) - 1
