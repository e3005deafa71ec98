"""Can the symmetry decision be trusted? Real T-LESS and MVTec ITODD models
against their published annotations, and the labelled synthetic corpus
(``tests.support.corpus``: 16 kinds of objects as meshes, noisy clouds and
scan-like meshes, each moved at random), with cross-validated figures.

    python -m benchmarks.real_models [--realdata ../shared/realdata] [--repeats 3] [--jobs 2] [--no-corpus]

The textured models (``textured/``, annotated as BOP does for textured
sets) are analysed in both conventions: the appearance convention (their
default) is measured against the annotations, the geometry convention beside
it, with what an appearance analysis costs over the geometric one on the same
model (median of ``--repeats`` runs each).

Per set: **agreement** (the group is the annotation), **resolved** (agrees,
or flagged with the annotation among the alternatives), the **review rate**
and the **silent over-claims** (a group that is not a subgroup of the
annotation, unflagged), and the time per model. Every claimed symmetry of a
real model is re-measured (mean deviation, share of the surface within 2 % of
the diameter) on an independent sample set.

**Cross-validation.** The firm limits (share of the surface beyond the
tolerance, 99th-percentile depth, mean above the median) were chosen on
these sets. Leave one kind of object out (each corpus family, and T-LESS and
ITODD each as one kind), choose the limits on the rest from a grid (no silent
over-claim even with limits ``SAFETY`` times looser, then the fewest
unresolved models, then the fewest flags), apply them to the kind left out:
the summed counts say how the rule does on kinds of objects it was not chosen on. The grid search replays each model's
standard-rule decisions (statistics recorded once), so a cross-validated
figure costs no re-analysis.
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import pimech
from pimech.symmetry import can_contain
from pimech.symmetry.given import GivenSymmetries
from pimech.symmetry.oracle import SurfaceOracle
from pimech.symmetry.review import noise_floor
from pimech.thresholds import thresholds
from tests.support import corpus, shapes

ROOT = Path(__file__).resolve().parents[1]
DETECT = importlib.import_module("pimech.symmetry.detect")  # the module, not the function of that name
#: The grid of firm limits searched: surface share, depth (diameters), mean above median (diameters),
#: and where the details are (:mod:`pimech.symmetry.evidence`): the balance about a continuous
#: axis below which they go all around, the share of them standing out below which they are cut in.
GRID = list(itertools.product((0.03, 0.04, 0.05, 0.06, 0.08), (0.04, 0.05, 0.065, 0.08, 0.10),
                              (0.0015, 0.0025, 0.004), (0.2, 0.35, 0.5), (0.15, 0.3, 0.5)))
Limits = tuple[float, float, float, float, float]


@dataclass
class Outcome:
    name: str
    kind: str  # the family (cross-validation unit)
    representation: str
    want: str
    found: str
    review: bool
    offered: list[str]
    seconds: float
    standard: str  # the standard rule's group, before any judgement is withheld
    #: passed decisions: outside, depth, mean - median, median (÷ D), and for a continuous one its
    #: evidence (balance, largest share, largest region's balance, protrusion or None), else None
    decisions: list[tuple[float, float, float, float, Any]]
    noise: float
    review_cost: float = 1.0  # the analysis's time over its time with the standard run alone

    @property
    def agree(self) -> bool:
        return self.found == self.want

    @property
    def resolved(self) -> bool:
        return self.agree or (self.review and self.want in self.offered)

    @property
    def silent_over_claim(self) -> bool:
        return not can_contain(self.want, self.found) and not self.review


def run_one(item: tuple[str, str, str, str, Any]) -> Outcome:
    """Analyse one model, recording the standard rule's group and passed decisions for the grid search
    (the standard run is repeated once inside, answered from the oracle's memory)."""
    name, kind, representation, want, source = item
    recorded: dict[str, Any] = {}
    decide = DETECT.decide

    def spy(run, rule, diameter):
        if "group" in recorded:  # the appearance convention's second decision, by shape alone
            return decide(run, rule, diameter)
        start = time.perf_counter()
        recorded["group"], _ = run(rule)
        recorded["standard_s"] = time.perf_counter() - start
        tests = [t for a in recorded["group"].axes for t in a.folds]
        recorded["noise"], recorded["d"] = noise_floor(tests, rule) / diameter, diameter
        start = time.perf_counter()
        try:
            return decide(run, rule, diameter)
        finally:
            recorded["decide_s"] = time.perf_counter() - start

    DETECT.decide = spy
    try:
        start = time.perf_counter()
        report = pimech.analyze(Path(source) if isinstance(source, str) else source)
        seconds = time.perf_counter() - start
    finally:
        DETECT.decide = decide
    sym, d = report.symmetry, recorded["d"]
    decisions = [(t.outside, t.depth / d, (t.mean - t.median) / d, t.median / d, _located(t))
                 for a in recorded["group"].axes for t in a.folds if t.passed]
    # What a flagged model pays over an unflagged one: the whole analysis against the same analysis
    # with the standard run as its only run. The spy's standard run is the real one; the decision's
    # own repeat of it is answered from the oracle's memory (refinements and queries), so the
    # decision's time is what the reruns of a close call add.
    alone = seconds - recorded["decide_s"]
    cost = seconds / max(alone, 1e-9)
    return Outcome(name, kind, representation, want, sym.name, sym.review, [a["group"] for a in sym.alternatives],
                   seconds, recorded["group"].name, decisions, recorded["noise"], cost)


def _located(test: Any) -> Any:
    e = test.evidence
    return None if e is None else (e.balance, e.largest_share, e.largest_balance, e.protrusion)


def _firm(decision: tuple[float, float, float, float, Any], noise: float, limits: Limits) -> bool:
    out, dep, spread, med, located = decision
    area, depth, excess, balance, recess = limits
    if out <= area and dep <= depth and spread <= excess and med <= noise + excess:
        return True
    if located is None or med > noise + excess:
        return False
    overall, share, largest, protrusion = located
    around = overall <= balance and (share <= thresholds.region_share or largest <= balance)
    return around or (protrusion is not None and protrusion <= recess)


def replay(o: Outcome, limits: Limits) -> tuple[bool, bool, bool]:
    """(flagged, resolved, silent over-claim) of a model under other limits."""
    flagged = any(not _firm(decision, o.noise, limits) for decision in o.decisions)
    over = not can_contain(o.want, o.standard)
    resolved = (o.standard == o.want) or (flagged and over) or (flagged and o.want in o.offered + [o.standard])
    return flagged, resolved, over and not flagged


#: Limits are chosen so that the training kinds stay free of silent over-claims
#: even with every limit this much looser: a model that only just escapes a
#: flag on the kinds seen says nothing for a kind not seen.
SAFETY = 1.25


def cost(outcomes: list[Outcome], limits: Limits) -> float:
    """What the limits are chosen by: silent over-claims (with the safety factor) first, then
    unresolved models, then flags."""
    rows = [replay(o, limits) for o in outcomes]
    unsafe = sum(replay(o, tuple(SAFETY * x for x in limits))[2] for o in outcomes)  # type: ignore[arg-type]
    return 100.0 * unsafe + 10.0 * sum(not r for _, r, _ in rows) + sum(f for f, _, _ in rows)


def cross_validate(outcomes: list[Outcome], held: list[Outcome] | None = None
                   ) -> tuple[dict[str, int], list[tuple[str, Limits]]]:
    """Leave each kind of ``held`` (default: all) out of ``outcomes``, choose the limits on the rest,
    apply them to the kind left out."""
    totals = {"models": 0, "resolved": 0, "flagged": 0, "silent_over_claims": 0}
    chosen = []
    for kind in sorted({o.kind for o in (outcomes if held is None else held)}):
        train = [o for o in outcomes if o.kind != kind]
        best = min(GRID, key=lambda g: (cost(train, g), -g[0]))
        chosen.append((kind, best))
        for o in (o for o in outcomes if o.kind == kind):
            flagged, resolved, silent = replay(o, best)
            if silent or not resolved:
                verdict = "a silent over-claim" if silent else "unresolved"
                print(f"  held out: {o.name} ({o.standard} for {o.want}) is {verdict} with the limits chosen "
                      f"without {kind}: {best}")
            totals["models"] += 1
            totals["resolved"] += resolved
            totals["flagged"] += flagged
            totals["silent_over_claims"] += silent
    return totals, chosen


def summary(label: str, outcomes: list[Outcome]) -> str:
    n = len(outcomes)
    times = [o.seconds for o in outcomes]
    flagged = [o.review_cost for o in outcomes if o.review]
    cost = (f"; a flagged model costs {np.median(flagged):.2f}x (max {max(flagged):.2f}x) its standard run alone"
            if flagged else "")
    return (f"{label:<34} {n:>4} models: agreement {sum(o.agree for o in outcomes):>3}, resolved "
            f"{sum(o.resolved for o in outcomes):>3} ({100 * sum(o.resolved for o in outcomes) / n:.0f} %), flagged "
            f"{sum(o.review for o in outcomes):>3} ({100 * sum(o.review for o in outcomes) / n:.0f} %), silent "
            f"over-claims {sum(o.silent_over_claim for o in outcomes)}; median {np.median(times):.2f} s, "
            f"max {max(times):.2f} s per model{cost}")


def claims_hold(report, geometry) -> tuple[float, float]:
    """Worst mean deviation and worst share within 2 % over the exported transforms (% of the diameter)."""
    oracle = SurfaceOracle(geometry, report.centroid)
    motions = GivenSymmetries.from_entry(report.to_dict()["bop"]).motions(report.centroid)
    worst_mean, worst_within = 0.0, 100.0
    for rot, cen in motions:
        d = oracle.deviations(rot[None], cen[None], "refine")[0] / report.diameter
        worst_mean = max(worst_mean, 100 * float(d.mean()))
        worst_within = min(worst_within, 100 * float((d <= 0.02).mean()))
    return worst_mean, worst_within


def textured(realdata: Path, real: list[Outcome], repeats: int) -> None:
    """The textured models in both conventions, and the appearance analysis's cost over the geometric one."""
    annotations = json.loads((realdata / "annotations.json").read_text())
    rows = [o for o in real if "appearance" in annotations[o.name]]
    if not rows:
        return
    print(f"\n{'textured model':<30}{'want':>6}{'appearance':>12}{'review':>8}  {'offered':<14}{'geometry':>10}"
          f"{'review':>8}{'s (app.)':>10}{'s (geo.)':>10}{'ratio':>7}")
    ratios = []
    for o in rows:
        path = realdata / o.name
        times = {}
        for convention in ("appearance", "geometry"):
            runs = []
            for _ in range(repeats):
                start = time.perf_counter()
                report = pimech.analyze(path, convention=convention)
                runs.append(time.perf_counter() - start)
            times[convention] = (float(np.median(runs)), report)
        shape = times["geometry"][1].symmetry
        ratio = times["appearance"][0] / times["geometry"][0]
        ratios.append(ratio)
        print(f"{o.name:<30}{o.want:>6}{o.found:>12}{'yes' if o.review else '':>8}  {','.join(o.offered):<14}"
              f"{shape.name:>10}{'yes' if shape.review else '':>8}{times['appearance'][0]:>10.2f}"
              f"{times['geometry'][0]:>10.2f}{ratio:>7.2f}")
    print(summary("textured models (appearance)", rows))
    print(f"an appearance analysis costs {np.median(ratios):.2f}x the geometric one (median; max "
          f"{max(ratios):.2f}x; target <= 1.3x)")


def real_items(realdata: Path) -> list[tuple[str, str, str, str, Any]]:
    annotations = json.loads((realdata / "annotations.json").read_text())
    return [(name, name.split("/")[0], "real", a["group"], str(realdata / name)) for name, a in annotations.items()]


def corpus_items() -> list[tuple[str, str, str, str, Any]]:
    items = []
    for k, sample in enumerate(corpus.samples()):
        q, d = shapes.random_motion(1000 + k, shift=20.0)
        shape = sample.shape(k)
        moved = shapes.moved(shape, q, d) if isinstance(shape, tuple) else shape @ q.T + d
        items.append((sample.name, sample.family.name, sample.representation, sample.family.group, moved))
    return items


def real_figures(realdata: Path, repeats: int) -> list[Outcome]:
    """The development set, one line a model (median of ``repeats`` timings), and its summaries."""
    print(f"{'model':<18}{'faces':>7}{'want':>7}{'found':>7}{'review':>8}  {'offered':<12}{'mean %D':>9}"
          f"{'≤2 % D':>8}{'s':>7}   reason")
    real = []
    for item in real_items(realdata):
        outcome = run_one(item)
        times = [outcome.seconds]
        for _ in range(repeats - 1):
            start = time.perf_counter()
            report = pimech.analyze(Path(item[4]))
            times.append(time.perf_counter() - start)
        outcome.seconds = float(np.median(times))
        report = pimech.analyze(Path(item[4]))
        mean, within = claims_hold(report, pimech.load(Path(item[4])))
        real.append(outcome)
        print(f"{outcome.name:<18}{report.n_faces:>7}{outcome.want:>7}{outcome.found:>7}"
              f"{'yes' if outcome.review else '':>8}  {','.join(outcome.offered):<12}{mean:>9.3f}{within:>8.1f}"
              f"{outcome.seconds:>7.2f}   {report.symmetry.reason}")
    print(summary("development set (real models)", real))
    untextured = [o for o in real if not o.name.startswith("textured/")]
    print(summary("  without colour", untextured))
    textured(realdata, real, repeats)
    return real


def corpus_figures(jobs: int) -> list[Outcome]:
    """The synthetic corpus's outcomes, its disagreements and its summaries by role and representation."""
    with ProcessPoolExecutor(jobs) as pool:
        synthetic = list(pool.map(run_one, corpus_items()))
    for o in synthetic:
        if not o.agree:
            print(f"  {o.name:<40} want {o.want:<6} found {o.found:<6} review {o.review} offered {o.offered}")
    print(summary("synthetic corpus", synthetic))
    for role in ("detail", "feature"):
        kinds = {f.name for f in corpus.FAMILIES if f.role == role}
        print(summary(f"  {role}s ({len(kinds)} kinds)", [o for o in synthetic if o.kind in kinds]))
    for rep in ("mesh", "cloud", "scan"):
        print(summary(f"  {rep}es" if rep == "mesh" else f"  {rep}s", [o for o in synthetic
                                                                      if o.representation == rep]))
    return synthetic


def limit_figures(real: list[Outcome], outcomes: list[Outcome]) -> None:
    """The limits in use replayed in sample, and chosen by leave-one-kind-out cross-validation."""
    used = (thresholds.firm_area_ratio * 0.15, thresholds.firm_depth_ratio * 0.02, thresholds.firm_excess_ratio * 0.02,
            thresholds.around_balance, thresholds.recess_share)
    print(f"in-sample replay with the limits in use {tuple(round(x, 4) for x in used)}: " + ", ".join(
        f"{label} flagged {sum(replay(o, used)[0] for o in group)} of {len(group)}"
        for label, group in (("real", real), ("corpus", outcomes[len(real):])) if group))
    chosen: list[Any] = []
    for label, held in (("real models", real), ("corpus", outcomes[len(real):]), ("everything", outcomes)):
        if not held:
            continue
        totals, chosen = cross_validate(outcomes, held)
        print(f"cross-validated, {label} (leave one of {len(chosen)} kinds out): {totals['models']} models, resolved "
              f"{totals['resolved']} ({100 * totals['resolved'] / totals['models']:.0f} %), flagged "
              f"{totals['flagged']} ({100 * totals['flagged'] / totals['models']:.0f} %), silent over-claims "
              f"{totals['silent_over_claims']}")
    spread = {k: sorted({c[1][k] for c in chosen}) for k in range(5)}
    print(f"limits chosen per fold: area {spread[0]}, depth {spread[1]}, mean above median {spread[2]}, balance "
          f"{spread[3]}, cut in {spread[4]}; in use: " + ", ".join(f"{x:.3g}" for x in used))


def large_model_figure(realdata: Path) -> None:
    """A real model of more than 100k faces: itodd/obj_09 (44,802 faces), each triangle split in four
    (the same surface, four times the faces)."""
    import trimesh

    g = pimech.load(realdata / "itodd" / "obj_09.stl")
    v, f = trimesh.remesh.subdivide(g.vertices, g.faces)
    if len(f) < 100_000:
        v, f = trimesh.remesh.subdivide(v, f)
    start = time.perf_counter()
    report = pimech.analyze((v, f))
    print(f"itodd/obj_09 subdivided: {len(f)} faces, {report.symmetry.name}, {time.perf_counter() - start:.2f} s "
          "(load and clean-up included)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdata", type=Path, default=ROOT.parent / "shared" / "realdata")
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats per real model (one process)")
    parser.add_argument("--jobs", type=int, default=2, help="processes for the corpus")
    parser.add_argument("--no-corpus", action="store_true")
    args = parser.parse_args()
    pimech.analyze(next(iter(args.realdata.glob("*/*.stl"))))  # imports and caches warm
    real = real_figures(args.realdata, args.repeats)
    outcomes = list(real) + ([] if args.no_corpus else corpus_figures(args.jobs))
    limit_figures(real, outcomes)
    large_model_figure(args.realdata)


if __name__ == "__main__":
    main()
