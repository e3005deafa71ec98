"""Symmetry detection on real T-LESS and MVTec ITODD models against their
published annotations: group found, axis error, margin, origin and time per
model, the agreement count, and the time for a real model of 100k+ faces.

    python benchmarks/real_models.py [--realdata ../shared/realdata] [--repeats 3]

Every claimed symmetry is also re-measured (mean deviation and the share of the
surface within 2 % of the diameter) on an independent sample set.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import pimech
from pimech.symmetry.given import GivenSymmetries
from pimech.symmetry.oracle import SurfaceOracle

ROOT = Path(__file__).resolve().parents[1]


def main_axis(report):
    tests = [a for a in report.symmetry.axes if a.kind != "none"]
    if not tests:
        return None
    best = max(tests, key=lambda a: np.inf if a.kind == "continuous" else a.fold)
    return best, report.rotation @ best.axis


def claims_hold(report, geometry) -> tuple[float, float]:
    """Worst mean deviation and worst share within 2 % over the exported transforms (% of the diameter)."""
    oracle = SurfaceOracle(geometry, report.centroid)
    motions = GivenSymmetries.from_entry(report.to_dict()["bop"]).motions(report.centroid)
    if not motions:
        return 0.0, 100.0
    worst_mean, worst_within = 0.0, 100.0
    for rot, cen in motions:
        d = oracle.deviations(rot[None], cen[None], "refine")[0] / report.diameter
        worst_mean = max(worst_mean, 100 * float(d.mean()))
        worst_within = min(worst_within, 100 * float((d <= 0.02).mean()))
    return worst_mean, worst_within


def timed(source, repeats: int):
    times, report = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        report = pimech.analyze(source)
        times.append(time.perf_counter() - start)
    return report, float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdata", type=Path, default=ROOT.parent / "shared" / "realdata")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    annotations = json.loads((args.realdata / "annotations.json").read_text())
    pimech.analyze(next(iter(args.realdata.glob("*/*.stl"))))  # imports and caches warm
    print(f"{'model':<18}{'faces':>7}{'want':>7}{'found':>7}{'axis err°':>10}{'margin':>8}"
          f"{'mean %D':>9}{'≤2 % D':>8}{'origin (model frame)':>28}{'s':>7}")
    agree = 0
    for name, ann in annotations.items():
        path = args.realdata / name
        report, seconds = timed(path, args.repeats)
        found = report.symmetry.name
        agree += found == ann["group"]
        err, margin = "", ""
        axis = main_axis(report)
        if axis is not None:
            test, direction = axis
            margin = f"{test.margin:.2f}"
            if ann["axis_model_frame"] is not None:
                want = np.asarray(ann["axis_model_frame"], float)
                err = f"{np.degrees(np.arccos(min(1.0, abs(float(direction @ want))))):.2f}"
        else:  # the margin of the best rejected candidate
            rejected = [t.margin for a in report.symmetry.axes for t in a.folds]
            margin = f"{max(rejected):.2f}" if rejected else ""
        mean, within = claims_hold(report, pimech.load(path))
        origin = " ".join(f"{x:7.2f}" for x in report.origin)
        print(f"{name:<18}{report.n_faces:>7}{ann['group']:>7}{found:>7}{err:>10}{margin:>8}"
              f"{mean:>9.3f}{within:>8.1f}{origin:>28}{seconds:>7.2f}")
    print(f"agreement: {agree} of {len(annotations)}")

    # A real model of more than 100k faces: itodd/obj_09 (44,802 faces), each
    # triangle split in four (the same surface, four times the faces).
    import trimesh

    g = pimech.load(args.realdata / "itodd" / "obj_09.stl")
    v, f = trimesh.remesh.subdivide(g.vertices, g.faces)
    if len(f) < 100_000:
        v, f = trimesh.remesh.subdivide(v, f)
    report, seconds = timed((v, f), args.repeats)
    print(f"itodd/obj_09 subdivided: {len(f)} faces, {report.symmetry.name}, {seconds:.2f} s (median of "
          f"{args.repeats}, load and clean-up included)")


if __name__ == "__main__":
    main()
