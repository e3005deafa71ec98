"""Colour in point clouds: the group and the time of a coloured cloud, with its colour and without.

    python -m benchmarks.cloud_colour [--points 20000] [--repeats 3]

The coloured test shapes (a box and a cube with one red face, a cylinder with a red cap, one with a
red stripe), sampled as clouds with each point's colour, as an RGB-D scan gives them: per shape and
seed, the group in the appearance convention against the shape's own, and the median analysis time
of the cloud with its colour, without it (the same points, the file's colour columns dropped) and in
the geometry convention. The appearance convention decides twice: once with the colour, and once by
shape alone for the ``geometry`` alternative it offers, so its time is both. Then the same shapes as
meshes, for comparison.

(Run as a module from the repository root: it reuses the test suite's shapes.)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pimech
from tests.support import coloured

#: Each shape: its group as a camera sees it, and as a shape.
SHAPES = {"box_one_face": ("C2", "D2"), "cube_one_face": ("C4", "O"), "cylinder_one_cap": ("C_inf", "D_inf"),
          "cylinder_stripe": ("C2", "D_inf")}


def median_seconds(data: bytes, repeats: int, **options: str) -> tuple[float, str]:
    """The median time of ``repeats`` analyses of a PLY, and the group found."""
    times, group = [], ""
    for _ in range(repeats):
        start = time.perf_counter()
        group = pimech.analyze(data, format="ply", **options).symmetry.name
        times.append(time.perf_counter() - start)
    return float(np.median(times)), group


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    pimech.analyze(coloured.sampled(coloured.box_one_face(), 2000).ply(), format="ply")  # imports warm
    print(f"{'cloud':<22}{'colour':>8}{'shape':>8}{'with s':>9}{'without s':>11}{'geometry s':>12}{'ratio':>7}")
    ratios = []
    for name, (want, shape_group) in SHAPES.items():
        for seed in range(1, args.seeds + 1):
            cloud = coloured.sampled(getattr(coloured, name)(), args.points, seed)
            with_colour, found = median_seconds(cloud.ply(), args.repeats)
            without, bare = median_seconds(cloud.ply(coloured=False), args.repeats)
            geometric, _ = median_seconds(cloud.ply(), args.repeats, convention="geometry")
            ratios.append(with_colour / without)
            mark = "" if (found, bare) == (want, shape_group) else f"  (want {want}, {shape_group})"
            print(f"{name + ' #' + str(seed):<22}{found:>8}{bare:>8}{with_colour:>9.2f}{without:>11.2f}"
                  f"{geometric:>12.2f}{with_colour / without:>7.2f}{mark}")
    print(f"clouds of {args.points} points: colour adds {np.median(ratios):.2f}x (median), "
          f"{min(ratios):.2f}-{max(ratios):.2f}x")
    mesh_ratios = []
    for name in SHAPES:
        shape = getattr(coloured, name)()
        with_colour, _ = median_seconds(shape.ply(), args.repeats)
        geometric, _ = median_seconds(shape.ply(), args.repeats, convention="geometry")
        mesh_ratios.append(with_colour / geometric)
    print(f"the same shapes as meshes: colour adds {np.median(mesh_ratios):.2f}x (median), "
          f"{min(mesh_ratios):.2f}-{max(mesh_ratios):.2f}x")


if __name__ == "__main__":
    main()
