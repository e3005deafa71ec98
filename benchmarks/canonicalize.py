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
from pimech.rotations import axis_angle, close_group
from pimech.symmetry import cyclic, dihedral

X, Y, Z = np.eye(3)


def groups():
    g = (1 + np.sqrt(5)) / 2
    d111 = np.array([1, 1, 1]) / np.sqrt(3)
    return {
        "C1": ([np.eye(3)], []),
        "C2": (cyclic(Z, 2), []),
        "D2": (dihedral(Z, 2, X), []),
        "C6": (cyclic(Z, 6), []),
        "D12 (24)": (dihedral(Z, 12, X), []),
        "T (12)": (close_group([axis_angle(d111, 2 * np.pi / 3), axis_angle(Z, np.pi)]), []),
        "O (24)": (close_group([axis_angle(Z, np.pi / 2), axis_angle(d111, 2 * np.pi / 3)]), []),
        "I (60)": (close_group([axis_angle(np.array([0, 1, g]) / np.hypot(1, g), 2 * np.pi / 5),
                                axis_angle(d111, 2 * np.pi / 3)]), []),
        "C_inf": ([np.eye(3)], [Z]),
        "D_inf": ([np.eye(3), axis_angle(X, np.pi)], [Z]),
        "SO3": ([np.eye(3)], [X, Y, Z]),
    }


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
