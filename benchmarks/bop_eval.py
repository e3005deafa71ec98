"""``pimech bop eval``'s errors on many estimates (issue #34's targets: MSSD and MSPD of 50k
estimates in <= 60 s, VSD in <= 20 ms an estimate at 640 x 480).

    python -m benchmarks.bop_eval [--estimates 50000] [--lines mssd+mspd,vsd]

A test split of the tests' three models (a box, a cylinder with its continuous symmetry, a
generic polytope) with depth images, one estimate per ground truth made from it with noise;
prints the time of :func:`pimech.evaluate` (errors, matching and recalls) per error, and its
rate, in this process and on 2 local workers.
(Run as a module from the repository root.)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pimech.datasets.engine import LocalEngine
from pimech.evaluation import EVALUATION_PRELOAD, evaluate
from tests.support.bop_eval import write_eval_dataset, write_results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--estimates", type=int, default=50_000)
    parser.add_argument("--lines", default="vsd,mssd,mspd,mssd+mspd,vsd+mssd+mspd",
                        help="the errors timed, a line each (errors of one line joined by +)")
    parser.add_argument("--jobs", default="1,2", help="local worker counts, each timed (1: in this process)")
    args = parser.parse_args()
    images = max(1, round(args.estimates / 3.5))  # 3.5 ground truths per image on average, 10 per scene
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder) / "ds"
        lines = [line.split("+") for line in args.lines.split(",")]
        truths = write_eval_dataset(root, scenes=max(1, images // 10), images=min(10, images),
                                    depth=any("vsd" in errors for errors in lines))  # rendering takes minutes
        rng = np.random.default_rng(0)
        rows = [(s, i, o, float(rng.uniform()), Rotation.from_rotvec(rng.normal(size=3) * 0.03).as_matrix() @ r,
                 t + rng.normal(size=3) * 3, 0.1) for (s, i), gts in truths.items() for o, r, t, _ in gts]
        results = write_results(Path(folder) / "bench_ds-test.csv", rows)
        print(f"{len(rows)} estimates, {len(truths)} images")
        for jobs in (int(j) for j in args.jobs.split(",")):
            engine = LocalEngine(jobs, EVALUATION_PRELOAD)  # started before the clock, as the CLI's
            try:
                for errors in lines:
                    start = time.perf_counter()
                    (scores,) = evaluate(results, root, errors=errors, engine=engine)
                    took = time.perf_counter() - start
                    averages = ", ".join(f"AR_{e} {scores.recalls[e].mean():.3f}" for e in errors)
                    print(f"{engine.name:<18} {'+'.join(errors):<14} {took:7.2f} s   {len(rows) / took:8.0f} "
                          f"estimates/s   {took / len(rows) * 1e3:6.2f} ms an estimate   {averages}", flush=True)
            finally:
                engine.close()

if __name__ == "__main__":
    main()
