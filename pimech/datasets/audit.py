"""An audit of published annotations: every symmetry of a ``models_info.json``
re-measured on its model, beside what pimech detects.

Published files carry annotations that do not hold on their own models (a
box annotated ``D2`` whose flip fails, a can whose ``C_inf`` is missing), and
no tool checks them. Per object the audit runs two analyses on the same
engine and cache as ``models-info``: the published entry applied as given
symmetries (each element measured with the decision rule), and detection.
Both are judged in the analysis options' convention (:mod:`pimech.symmetry.colour`:
a textured model's published symmetries as the camera sees it, unless
``--convention geometry``), and every entry says which. The **verdict** compares them:

* ``published_fails`` — a published element does not hold on the model;
* ``published_misses`` — the model has a firm symmetry the file does not
  list (the detected group, conservative when flagged, is no subgroup of the
  published one);
* ``agrees`` — the published group is the detected one;
* ``review`` — otherwise: the published group holds but is larger than what
  pimech reports firmly, a judgement call for a person.

A disagreement is a finding, not an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..bop import model_files
from ..cache import ReportCache
from ..errors import OptionError
from ..option_table import CONVENTIONS
from ..options import AnalysisOptions
from ..report import Report
from ..symmetry import can_contain
from ..symmetry.given import GivenSymmetries
from .collection import CollectionResult, analyze_collection
from .engine import Engine

#: The verdicts, in the order they are decided, and what each says to a person.
VERDICT_TEXT = {"published_fails": "a published symmetry does not hold on the model",
                "published_misses": "the model has a firm symmetry the published entry does not list",
                "agrees": "the published group is the detected one",
                "review": "the published group holds only as a judgement call"}
VERDICTS = tuple(VERDICT_TEXT)


def read_models_info(path: str | Path) -> dict[int, GivenSymmetries]:
    """The published entries by obj id (each validated as given symmetries)."""
    out = {}
    for key, entry in GivenSymmetries.table_from_file(path).items():
        if not key.isdigit():
            raise OptionError(f"{path}: {key}", "is not an obj id (a models_info.json is keyed by numbers)")
        out[int(key)] = entry
    return out


def verdict(published: Report, detected: Report) -> str:
    """One of :data:`VERDICTS` (module text)."""
    given, found = published.require_symmetry(), detected.require_symmetry()
    if not all(element["holds"] for element in given.given):
        return "published_fails"
    if not can_contain(given.name, found.name):
        return "published_misses"
    return "agrees" if given.name == found.name else "review"


def _detected(report: Report) -> dict[str, Any]:
    sym = report.require_symmetry()
    return {"object_id": report.object_id, "group": sym.name, "review": sym.review, "reason": sym.reason,
            "alternatives": [{k: a[k] for k in ("group", "kind", "margin", "outside", "reason", "symmetries")}
                             for a in sym.alternatives],
            "symmetries": report.bop_symmetries()}


def finding(number: int, path: str, published: Report, detected: Report) -> dict[str, Any]:
    """The audit entry of one object."""
    given = published.require_symmetry()
    return {"obj_id": number, "file": path, "published": given.name, "detected": _detected(detected),
            "convention": detected.require_symmetry().convention,
            "elements": [{k: e[k] for k in ("element", "holds", "margin", "outside", "mean")} for e in given.given],
            "published_symmetries": published.bop_symmetries(), "verdict": verdict(published, detected)}


@dataclass
class Audit:
    """What an audit found: per obj id its entry, and what could not be audited."""

    findings: dict[int, dict[str, Any]] = field(default_factory=dict)
    reports: dict[int, Report] = field(default_factory=dict)  # detected, by obj id
    failures: list[tuple[str, str]] = field(default_factory=list)
    unlisted: list[int] = field(default_factory=list)  # models the file has no entry for
    missing: list[int] = field(default_factory=list)  # entries with no model file

    def counts(self) -> dict[str, int]:
        return {v: sum(f["verdict"] == v for f in self.findings.values()) for v in VERDICTS}

    def conventions(self) -> dict[str, int]:
        """How many objects were audited in each convention (:data:`pimech.option_table.CONVENTIONS`)."""
        return {c: sum(f["convention"] == c for f in self.findings.values()) for c in CONVENTIONS}

    def disagreements(self) -> list[dict[str, Any]]:
        return [f for _, f in sorted(self.findings.items()) if f["verdict"] != "agrees"]

    def to_dict(self) -> dict[str, Any]:
        return {"objects": {str(k): f for k, f in sorted(self.findings.items())}, "counts": self.counts(),
                "conventions": self.conventions(),
                "unlisted": self.unlisted, "missing": self.missing,
                "failures": [{"file": p, "error": m} for p, m in self.failures]}

    def line(self) -> str:
        counts = self.counts()
        used = ", ".join(f"{n} in {c}" for c, n in self.conventions().items() if n)
        return (f"{len(self.findings)} objects audited ({used or 'none'} convention): "
                + ", ".join(f"{counts[v]} {v}" for v in VERDICTS)
                + (f"; {len(self.failures)} failed" if self.failures else ""))


def audit(models_info: str | Path, models_dir: str | Path, options: AnalysisOptions, engine: Engine,
          cache: ReportCache | None = None, progress: bool = False) -> Audit:
    """Re-measure every published entry of ``models_info`` on its model of ``models_dir``."""
    published = read_models_info(models_info)
    files = model_files(models_dir)
    listed = [(n, p) for n, p in files if n in published]
    out = Audit(unlisted=[n for n, _ in files if n not in published],
                missing=sorted(set(published) - {n for n, _ in files}))
    overrides = {str(n): published[n] for n, _ in listed}
    given = analyze_collection(listed, options, engine, cache, keep_going=True, progress=progress,
                               overrides=overrides)
    detected = analyze_collection(listed, options, engine, cache, keep_going=True, progress=progress)
    out.failures = _failures(given, detected)
    for number, path in listed:
        if number in given.reports and number in detected.reports:
            out.findings[number] = finding(number, str(path), given.reports[number], detected.reports[number])
            out.reports[number] = detected.reports[number]
    return out


def _failures(*runs: CollectionResult) -> list[tuple[str, str]]:
    return list(dict.fromkeys(f for run in runs for f in run.failures))
