"""``pimech bop eval``'s errors on many estimates (targets: MSSD and MSPD of 50k estimates in <= 20 s
on 2 workers, VSD in <= 20 ms an estimate at 640 x 480, BOP24's run of 20k estimates in <= 20 s).

    python -m benchmarks.bop_eval [--estimates 50000] [--lines mssd+mspd,vsd,bop24]

A test split of the tests' three models (a box, a cylinder with its continuous symmetry, a
generic polytope) with depth images, one estimate per ground truth made from it with noise;
prints the time of :func:`pimech.evaluate` (errors, matching and recalls) per error, and its
rate, in this process and on 2 local workers; the line ``bop24`` times BOP 2024/2025's 6D
detection (its three errors, matching and mAP) on the same estimates.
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
from pimech.metrics import Symmetries, mspd, mssd
from tests.support.bop_eval import K, models, toolkit_error, toolkit_symmetries, write_eval_dataset, write_results

#: Pairs the toolkit's loops time (they take about 1 s per hundred pairs of a continuous symmetry).
TOOLKIT_PAIRS = 300
#: The toolkit's discretisation of a continuous symmetry (eval_calc_errors' max_sym_disc_step).
TOOLKIT_STEP = 0.01


def compare_with_toolkit(rows: list, truths: dict) -> None:
    """The same pairs' MSSD and MSPD by pimech (exact, batched per object) and by the toolkit's own
    ``pose_error`` over its own samples (``../shared/reference/bop_toolkit``, as the tests call it)."""
    infos = {o: e for o, (_, _, e) in models().items()}
    points = {o: v for o, (v, _, _) in models().items()}
    every = [(o, r, t, g_r, g_t) for s, i, o, _, r, t, _ in rows for g_obj, g_r, g_t, _ in truths[(s, i)] if g_obj == o]
    pairs = [p for obj in sorted(points) for p in [q for q in every if q[0] == obj][:TOOLKIT_PAIRS // len(points)]]
    sampled = {o: toolkit_symmetries(infos[o], TOOLKIT_STEP) for o in points}
    print(f"bop_toolkit's pose_error, sampled as misc.get_symmetry_transformations does: {len(pairs)} pairs, "
          f"its step {TOOLKIT_STEP}")
    for name in ("mssd", "mspd"):
        start = time.perf_counter()
        theirs = np.array([toolkit_error(name, r, t, r_gt, t_gt, points[o], sampled[o], np.asarray(K))
                           for o, r, t, r_gt, t_gt in pairs])
        their_time = time.perf_counter() - start
        start = time.perf_counter()
        ours = []
        for obj in sorted({p[0] for p in pairs}):
            r, t, r_gt, t_gt = (np.array([p[k] for p in pairs if p[0] == obj]) for k in range(1, 5))
            sym = Symmetries.from_bop(infos[obj])
            ours.append(mssd(r, t, r_gt, t_gt, points[obj], sym) if name == "mssd"
                        else mspd(r, t, r_gt, t_gt, np.asarray(K), points[obj], sym))
        our_time = time.perf_counter() - start
        above = theirs - np.concatenate(ours)
        print(f"{name:<5} pimech {our_time / len(pairs) * 1e3:6.3f} ms a pair (exact); the toolkit's loop "
              f"{their_time / len(pairs) * 1e3:7.3f} ms a pair, sampled: {above.min():.2g} to {above.max():.2g} "
              f"{'mm' if name == 'mssd' else 'px'} above the exact", flush=True)
    print("vsd   the toolkit's needs its own renderer (bop_renderer or its OpenGL one), which cannot be "
          "installed here: not timed")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--estimates", type=int, default=50_000)
    parser.add_argument("--lines", default="vsd,mssd,mspd,mssd+mspd,vsd+mssd+mspd,bop24",
                        help="the errors timed, a line each (errors of one line joined by +; bop24: BOP24's run)")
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
        compare_with_toolkit(rows, truths)
        for jobs in (int(j) for j in args.jobs.split(",")):
            engine = LocalEngine(jobs, EVALUATION_PRELOAD)  # started before the clock, as the CLI's
            try:
                for errors in lines:
                    start = time.perf_counter()
                    if errors == ["bop24"]:
                        (detection,) = evaluate(results, root, protocol="bop24", engine=engine)
                        took = time.perf_counter() - start
                        averages = f"bop24_mAP {detection.to_dict()['bop24_mAP']:.3f}"
                    else:
                        (scores,) = evaluate(results, root, protocol="bop19", errors=errors, engine=engine)
                        took = time.perf_counter() - start
                        averages = ", ".join(f"AR_{e} {scores.recalls[e].mean():.3f}" for e in errors)
                    print(f"{engine.name:<18} {'+'.join(errors):<14} {took:7.2f} s   {len(rows) / took:8.0f} "
                          f"estimates/s   {took / len(rows) * 1e3:6.2f} ms an estimate   {averages}", flush=True)
            finally:
                engine.close()

if __name__ == "__main__":
    main()
