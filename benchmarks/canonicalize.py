"""Canonicalisation throughput on 1M poses per group type, next to the
memory-bound floor: one batched numpy matmul of the same (N, 3, 3) array.

    python benchmarks/canonicalize.py [--poses 1000000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial.transform import Rotation

from pimech.canonical import canonicalize
from pimech.symmetry import standard_group

GROUPS = ["C1", "C2", "D2", "C6", "D12", "T", "O", "I", "C_inf", "D_inf", "SO3"]


def groups():
    """The standard groups of :func:`pimech.symmetry.standard_group`, labelled with their order."""
    out = {}
    for name in GROUPS:
        discrete, axes = standard_group(name)
        out[name if axes or len(discrete) < 12 else f"{name} ({len(discrete)})"] = (discrete, axes)
    return out


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=1_000_000)
    args = parser.parse_args()
    n = args.poses
    r = Rotation.random(n, random_state=np.random.default_rng(0)).as_matrix()
    other = Rotation.random(random_state=np.random.default_rng(1)).as_matrix()
    floor = best_of(lambda: np.matmul(r, other))
    print(f"{n} poses; floor (one batched matmul): {floor * 1e3:.1f} ms = {n / floor / 1e6:.1f} M poses/s")
    print(f"{'group':<10}{'ms':>9}{'M poses/s':>11}{'x floor':>9}")
    for name, (discrete, axes) in groups().items():
        t = best_of(lambda d=discrete, a=axes: canonicalize(r, d, a))
        print(f"{name:<10}{t * 1e3:>9.1f}{n / t / 1e6:>11.1f}{t / floor:>9.1f}")


if __name__ == "__main__":
    main()
