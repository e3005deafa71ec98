"""Analysis time and peak memory for meshes of 1k–1M faces and clouds of 10k–1M points.

Each case runs in a fresh process (so peak RSS is the case's own) and prints
one line: case, size, group found, load+analyse seconds (median of repeats),
and where the time goes (frame / symmetry), and peak RSS.

    python benchmarks/analyze.py            # all cases
    python benchmarks/analyze.py --quick    # up to 100k
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CASE = r"""
import json, resource, sys, time
import numpy as np, trimesh
import pimech
from pimech import analysis as rep

kind, size, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])

def torus(faces, bumpy):
    # A closed torus grid with about `faces` triangles (2 nu nv).
    nu = max(8, int(round(np.sqrt(faces / 2 * 3))))
    nv = max(4, int(round(faces / 2 / nu)))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                       np.linspace(0, 2 * np.pi, nv, endpoint=False), indexing="ij")
    # Bumpy: lobes of 5-8 % of the diameter, no symmetry left even up to details.
    tube = 12 + (6 * np.sin(3 * u + 0.7) + 4 * np.cos(2 * v + u) if bumpy else 0)
    big = 40 + (9 * np.cos(u + 0.3) if bumpy else 0)
    pts = np.stack([(big + tube * np.cos(v)) * np.cos(u), (big + tube * np.cos(v)) * np.sin(u),
                    tube * np.sin(v) * (1.3 if bumpy else 1.0)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, f

def isotropic_cylinder(sections):
    # Closed, unit radius, h = 1.6697: its inertia is isotropic (h² = 3 r² for a
    # solid cylinder; this h for the surface), so no principal axis is defined
    # and the search runs over the whole sphere. Moved rigidly off the origin.
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    pts = np.concatenate([np.column_stack([ring, np.full(sections, z)]) for z in (-0.83485, 0.83485)]
                         + [np.array([[0, 0, -0.83485], [0, 0, 0.83485]])])
    k = np.arange(sections); n = (k + 1) % sections
    bot, top = 2 * sections, 2 * sections + 1
    f = np.concatenate([np.stack([k, n, n + sections], -1), np.stack([k, n + sections, k + sections], -1),
                        np.stack([np.full(sections, bot), n, k], -1),
                        np.stack([np.full(sections, top), k + sections, n + sections], -1)])
    q = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    q *= np.sign(np.linalg.det(q))
    return pts @ q.T + [10.0, -4.0, 7.0], f

if kind == "asymmetric":
    source = torus(size, bumpy=True)
elif kind == "isotropic":
    source = isotropic_cylinder(max(16, size // 4))
elif kind == "torus":  # a torus of revolution: D_inf
    source = torus(size, bumpy=False)
else:  # noisy cloud of a hexagonal prism
    ang = np.arange(6) * np.pi / 3
    ring = np.column_stack([np.cos(ang), np.sin(ang)]) * 30
    pts = np.concatenate([np.column_stack([ring, np.full(6, z)]) for z in (-10, 10)])
    m = trimesh.convex.convex_hull(pts)
    cloud = m.sample(size)
    source = cloud + np.random.default_rng(0).normal(size=cloud.shape) * 0.003 * 63

timings = {"frame": 0.0, "symmetry": 0.0}
orig_detect = rep.detect
def timed_detect(*a, **k):
    t = time.perf_counter(); out = orig_detect(*a, **k); timings["symmetry"] += time.perf_counter() - t
    return out
rep.detect = timed_detect
runs = []
for _ in range(repeats):
    timings["symmetry"] = 0.0
    t = time.perf_counter()
    r = pimech.analyze(source)
    runs.append((time.perf_counter() - t, timings["symmetry"]))
runs.sort()
total, symmetry = runs[len(runs) // 2]
faces = len(source[1]) if isinstance(source, tuple) else 0
points = len(source[0]) if isinstance(source, tuple) else len(source)
print(json.dumps({"case": kind, "faces": faces, "points": points, "group": r.symmetry.name,
                  "seconds": total, "symmetry_seconds": symmetry,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    sizes = [1_000, 10_000, 100_000] + ([] if args.quick else [1_000_000])
    cases = [(k, s) for k in ("asymmetric", "torus") for s in sizes] + [("isotropic", 512)]
    cases += [("cloud", s) for s in ([10_000, 100_000] + ([] if args.quick else [1_000_000]))]
    print(f"{'case':<11}{'faces':>9}{'points':>9}{'group':>7}{'total s':>9}{'symm s':>8}{'peak MB':>9}")
    for kind, size in cases:
        out = subprocess.run([sys.executable, "-c", CASE, kind, str(size), str(args.repeats)],
                             capture_output=True, text=True, check=True).stdout
        row = json.loads(out.strip().splitlines()[-1])
        print(f"{row['case']:<11}{row['faces']:>9}{row['points']:>9}{row['group']:>7}"
              f"{row['seconds']:>9.3f}{row['symmetry_seconds']:>8.3f}{row['peak_rss_mb']:>9.0f}")


if __name__ == "__main__":
    main()
