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
from pimech.rotations import axis_angle, rotation_angle, rotation_axis
from pimech.symmetry import can_contain
from pimech.symmetry.given import GivenSymmetries
from pimech.symmetry.oracle import SurfaceOracle, surface_samples
from pimech.symmetry.rule import Rule
from pimech.thresholds import thresholds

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


#: Samples no detection run saw: another seed than the detector's coarse, refine, fine and indexed sets.
FRESH_SEED = 77_001
FRESH_SAMPLES = 4000
#: With 2 x 4000 samples, the share beyond the tolerance is measured within ±0.4 % (one standard
#: deviation at 15 %): a bound on it is met within 1.5 %.
SAMPLING = 0.015


class Fresh:
    """Exact deviations of a model on fresh samples, in the model frame, in the report's convention
    (a textured model's with its colour) or, with ``convention``, in that one."""

    def __init__(self, name, report, convention=None):
        geometry = pimech.load(REALDATA / name)
        self.report, self.centre = report, report.centroid
        convention = convention or report.symmetry.convention
        self.oracle = SurfaceOracle(geometry, self.centre, 0.02 * report.diameter if convention == "appearance"
                                    else None)
        local = geometry.vertices - self.centre
        self.samples, self.faces, self.bary = surface_samples(local, geometry.faces, FRESH_SAMPLES,
                                                              geometry.face_areas, FRESH_SEED, return_faces=True)
        self.rule = Rule.for_model(0.02, 0.15, report.diameter)

    def statistics(self, rotation, point):
        """The rule's statistics of ``x -> R (x - p) + p`` (model frame)."""
        p = np.asarray(point) - self.centre
        return self.rule.statistics(self.oracle.measure(self.samples, np.asarray(rotation)[None], p[None],
                                                        self.faces, self.bary))

    def entry_motions(self, entry):
        return GivenSymmetries.from_entry(entry).motions(np.zeros(3))


def grown(rule: Rule, kind: str, alternative: dict) -> tuple[float, float, float]:
    """(area, mean, depth) limits an offered group must meet: a detail passes the standard limits,
    a near miss the limits widened by the close margin, an under-claim the limits its own
    statistics were offered within."""
    if kind in ("detail", "geometry"):  # a geometry group is measured by shape alone (test_claimed_...)
        return rule.detail_area, rule.mean_limit, rule.depth_limit
    grow = 1.0 + thresholds.close_margin
    if kind == "near_miss":
        return rule.detail_area * grow, rule.mean_limit * grow, rule.depth_limit
    return (max(rule.detail_area, alternative["outside"] * grow), max(rule.mean_limit, alternative["mean"] * grow),
            rule.depth_limit)


@pytest.mark.parametrize("name", sorted(ANNOTATIONS))
def test_claimed_symmetries_hold(name, reports):
    """Each exported BOP transform, and each offered group's, maps the model onto itself by the
    rule's standard, re-measured with exact distances on samples detection never saw; a C1 model's
    nearest candidate rotation is no firm symmetry there."""
    report = report_of(name, reports)
    fresh = Fresh(name, report)
    rule = fresh.rule
    for rot, point in fresh.entry_motions(report.bop_symmetries()):
        stats = fresh.statistics(rot, point)
        assert stats.mean[0] <= rule.mean_limit
        assert stats.outside[0] <= rule.detail_area + SAMPLING
        assert stats.depth[0] <= rule.depth_limit * 1.05
    shape = Fresh(name, report, "geometry") if report.symmetry.convention == "appearance" else fresh
    for alternative in report.symmetry.alternatives:
        area, mean, depth = grown(rule, alternative["kind"], alternative)
        measured = shape if alternative["kind"] == "geometry" else fresh
        for rot, point in measured.entry_motions(alternative["symmetries"]):
            stats = measured.statistics(rot, point)
            assert stats.mean[0] <= mean * 1.05, (alternative["group"], stats.mean[0] / report.diameter)
            assert stats.outside[0] <= area + SAMPLING, (alternative["group"], stats.outside[0])
            assert stats.depth[0] <= depth * 1.05
    if report.symmetry.name == "C1":
        axis, angle = nearest_candidate(report.symmetry)
        u = report.rotation @ axis.axis
        point = report.origin + report.rotation @ axis.point
        stats = fresh.statistics(axis_angle(u, np.radians(angle)), point)
        firm = bool(rule.passes(stats)[0] and rule.firm(stats)[0])
        assert not firm, (angle, stats.outside[0], stats.mean[0] / report.diameter)


def nearest_candidate(sym):
    """The tested rotation that came nearest to a symmetry: the best-margin fine decision, or where
    every fold was screened out, the best 360°/N of the axes' profiles."""
    decided = [(t.margin, a, t.angle_deg) for a in sym.axes for t in a.folds]
    folds = {round(360.0 / n, 9) for n in range(2, 25)}
    profiled = [(m, a, angle) for a in sym.axes for angle, m in zip(a.profile["angles_deg"], a.profile["margin"],
                                                                     strict=True) if round(angle, 9) in folds]
    _, axis, angle = max(decided or profiled, key=lambda c: c[0])
    return axis, angle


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


TEXTURED = sorted(n for n, a in ANNOTATIONS.items() if "appearance" in a)


def test_textured_models_are_judged_as_the_camera_sees_them(reports):
    """The textured development models' target: BOP's group, at most 1 of them flagged, no silent
    over-claim; as shapes alone each is at least as symmetric as BOP's group, and offered so."""
    flagged = []
    for name in TEXTURED:
        sym = report_of(name, reports).symmetry
        want = ANNOTATIONS[name]["group"]
        assert sym.convention == "appearance"
        assert sym.name == want or (sym.review and want in [a["group"] for a in sym.alternatives]), name
        assert can_contain(want, sym.name)
        flagged += [name] if sym.review else []
        shape = pimech.analyze(REALDATA / name, convention="geometry").symmetry
        assert shape.convention == "geometry" and can_contain(shape.name, sym.name)
        offered = [a["group"] for a in sym.alternatives if a["kind"] == "geometry"]
        assert offered == ([] if shape.name == sym.name else [shape.name])
    assert len(flagged) <= 1, flagged


def test_resolved_count_and_review_rate(reports):
    """The development set's targets: every model resolved, at most 15 % flagged, and the reported
    group the published one on at least 85 % of the models."""
    syms = {n: report_of(n, reports).symmetry for n in ANNOTATIONS}
    resolved = sum(s.name == a["group"] or (s.review and a["group"] in [x["group"] for x in s.alternatives])
                   for s, a in zip(syms.values(), ANNOTATIONS.values(), strict=True))
    agree = sum(s.name == a["group"] for s, a in zip(syms.values(), ANNOTATIONS.values(), strict=True))
    flagged = sum(s.review for s in syms.values())
    assert resolved == len(ANNOTATIONS)
    assert flagged <= 0.15 * len(ANNOTATIONS), [n for n, s in syms.items() if s.review]
    assert agree >= 0.85 * len(ANNOTATIONS), [(n, s.name) for n, s in syms.items()
                                              if s.name != ANNOTATIONS[n]["group"]]
