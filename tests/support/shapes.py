"""Analytic test shapes with known symmetry groups, built on the fly."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation


def mesh(m: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def box(a: float = 1.0, b: float = 2.0, c: float = 3.0):
    return mesh(trimesh.creation.box((a, b, c)))


def cube(a: float = 1.0):
    return box(a, a, a)


def polygon(n: int, r: float = 1.0, phase: float = 0.0) -> np.ndarray:
    ang = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


def prism(n: int, r: float = 1.0, h: float = 0.8, twist: float = 0.0, layers: int = 1):
    """Regular n-gon prism along z (D_n); ``twist`` radians over the height."""
    rings = []
    for k in range(layers + 1):
        z = -h / 2 + h * k / layers
        ring = polygon(n, r, twist * k / layers)
        rings.append(np.column_stack([ring, np.full(n, z)]))
    v = np.concatenate([*rings, [[0, 0, -h / 2]], [[0, 0, h / 2]]])
    bottom, top = len(v) - 2, len(v) - 1
    faces = []
    for k in range(layers):
        for i in range(n):
            a, b = k * n + i, k * n + (i + 1) % n
            c, d = a + n, b + n
            faces += [[a, b, d], [a, d, c]]
    for i in range(n):
        faces.append([bottom, (i + 1) % n, i])
        faces.append([top, layers * n + i, layers * n + (i + 1) % n])
    return v, np.array(faces)


def pyramid(n: int, r: float = 1.0, h: float = 1.2):
    """Regular n-gon pyramid, apex on +z (C_n)."""
    ring = np.column_stack([polygon(n, r), np.zeros(n)])
    v = np.concatenate([ring, [[0, 0, h]], [[0, 0, 0]]])
    apex, base = n, n + 1
    faces = []
    for i in range(n):
        faces.append([i, (i + 1) % n, apex])
        faces.append([base, (i + 1) % n, i])
    return v, np.array(faces)


def cylinder(r: float = 0.5, h: float = 2.0, sections: int = 128):
    return mesh(trimesh.creation.cylinder(r, h, sections=sections))


def cone(r: float = 0.6, h: float = 1.5, sections: int = 128):
    return mesh(trimesh.creation.cone(r, h, sections=sections))


def sphere(subdivisions: int = 4):
    return mesh(trimesh.creation.icosphere(subdivisions=subdivisions))


def tetrahedron():
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    return mesh(trimesh.convex.convex_hull(v))


def icosahedron():
    return mesh(trimesh.creation.icosahedron())


def asymmetric(seed: int = 3):
    """A generic convex polytope: no symmetry at all (C1)."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(14, 3)) * [1.0, 1.6, 2.3]
    return mesh(trimesh.convex.convex_hull(pts))


def cyclic(n: int, seed: int = 5):
    """Convex hull of n rotated copies of a generic chiral point set: exactly C_n."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(4, 3)) * [0.5, 0.3, 0.6] + [1.0, 0.0, 0.0]
    base[:, 2] += np.array([0.9, -0.4, 0.2, -0.7])  # break any z-mirror
    pts = np.concatenate([Rotation.from_euler("z", 2 * np.pi * k / n).apply(base) for k in range(n)])
    pts = np.concatenate([pts, [[0.0, 0.0, 1.3]]])  # an apex: no perpendicular 2-fold axis
    return mesh(trimesh.convex.convex_hull(pts))


def c2_shape(seed: int = 7):
    """A shape whose only symmetry is one 2-fold axis (z)."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(7, 3)) * [1.0, 0.6, 0.8] + [0.6, 0.2, 0.0]
    pts = np.concatenate([base, base * [-1, -1, 1]])
    return mesh(trimesh.convex.convex_hull(pts))


def random_motion(seed: int, shift: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * shift


def moved(shape, q: np.ndarray, d: np.ndarray):
    v, f = shape
    return v @ q.T + d, f


def subdivide_one_face(shape, times: int):
    """Split face 0 of a mesh ``times`` times, always the newest sub-triangle."""
    v, f = shape
    v = [tuple(x) for x in v]
    faces = [tuple(x) for x in f]
    target = 0
    for _ in range(times):
        a, b, c = faces[target]
        centre = tuple((np.array(v[a]) + np.array(v[b]) + np.array(v[c])) / 3)
        v.append(centre)
        m = len(v) - 1
        faces[target] = (a, b, m)
        faces.append((b, c, m))
        faces.append((c, a, m))
        target = len(faces) - 1
    return np.array(v), np.array(faces)


# ------------------------------------------------------------------ real-like shapes
def tube(r: float = 0.5, h: float = 2.0, sections: int = 96, layers: int = 24, dent=None):
    """A closed cylinder tessellated in layers; ``dent(theta, z) -> depth`` pushes the side inwards."""
    theta = 2 * np.pi * np.arange(sections) / sections
    zs = np.linspace(-h / 2, h / 2, layers + 1)
    rings = []
    for z in zs:
        depth = np.zeros(sections) if dent is None else np.array([dent(t, z) for t in theta])
        rr = r - depth
        rings.append(np.column_stack([rr * np.cos(theta), rr * np.sin(theta), np.full(sections, z)]))
    v = np.concatenate([*rings, [[0, 0, -h / 2]], [[0, 0, h / 2]]])
    bottom, top = len(v) - 2, len(v) - 1
    faces = []
    for k in range(layers):
        for i in range(sections):
            a, b = k * sections + i, k * sections + (i + 1) % sections
            faces += [[a, b, b + sections], [a, b + sections, a + sections]]
    for i in range(sections):
        faces.append([bottom, (i + 1) % sections, i])
        faces.append([top, layers * sections + i, layers * sections + (i + 1) % sections])
    return v, np.array(faces)


def notched_cylinder(depth: float = 0.06, width: float = 0.35, height: float = 0.5):
    """A cylinder (r 0.5, h 2) with one notch pressed into its side: C_inf up to a detail."""

    def dent(t, z):
        dt = np.angle(np.exp(1j * t))
        return depth if abs(dt) < width / 2 and abs(z - 0.3) < height / 2 else 0.0

    return tube(dent=dent)


def with_parts(base, *parts):
    """Concatenate meshes (a base and attached details) into one triangle set."""
    vs, fs, n = [], [], 0
    for v, f in (base, *parts):
        vs.append(np.asarray(v, float))
        fs.append(np.asarray(f) + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def block(size, centre):
    m = trimesh.creation.box(size)
    m.apply_translation(centre)
    return mesh(m)


def lettered_box(a: float = 3.0, b: float = 2.0, c: float = 1.0, count: int = 5, seed: int = 2):
    """A box with small raised 'letters' on its top face: D2 up to details."""
    rng = np.random.default_rng(seed)
    letters = []
    for k in range(count):
        w, d = rng.uniform(0.08, 0.18, size=2)
        x = -0.6 * a / 2 + 1.2 * (a / 2) * k / max(count - 1, 1)
        letters.append(block((w, d, 0.04), (x, rng.uniform(-0.3, 0.3) * b, c / 2 + 0.02 - 0.002)))
    return with_parts(box(a, b, c), *letters)


def turned_twofold(bump: float = 0.12, seed: int = 7):
    """A C2 part (2-fold about z) stretched along z until the moments about x
    and z are nearly equal, with one small block that breaks the 2-fold a
    little and turns the principal axes of that plane far away from z."""
    v, f = c2_shape(seed)
    from pimech.mass import surface_mass_properties

    def moments(stretch):
        w = v * [1.0, 1.0, stretch]
        t = surface_mass_properties(w, f).tensor
        return t[0, 0], t[2, 2]

    lo, hi = 0.2, 5.0
    for _ in range(60):  # bisect I_xx(stretch) = I_zz(stretch)
        mid = 0.5 * (lo + hi)
        a, b = moments(mid)
        lo, hi = (mid, hi) if (a - b) * (moments(lo)[0] - moments(lo)[1]) > 0 else (lo, mid)
    w = v * [1.0, 1.0, 1.01 * mid]
    top = w[np.argmax(w[:, 0] + w[:, 2])]  # a corner far out in x and z
    return with_parts((w, f), block((bump, bump, bump), top - 0.4 * bump * np.sign(top)))


def off_centre_axis(knob: float = 0.18):
    """A cylinder with a block on one side: still C_inf up to a detail (8 % of
    the diameter deep, a firm call), but its axis no longer passes through the centroid."""
    v, f = tube(r=0.5, h=2.0)
    return with_parts((v, f), block((knob, knob, knob), (0.5 + knob / 2 - 0.01, 0.0, 0.0)))


def bumpy_torus(faces: int):
    """A closed torus grid of about ``faces`` triangles, bumped out of every symmetry (any size, in
    milliseconds: the large model of memory tests)."""
    nu = max(8, round(np.sqrt(faces / 2 * 3)))
    nv = max(4, round(faces / 2 / nu))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False), np.linspace(0, 2 * np.pi, nv, endpoint=False),
                       indexing="ij")
    tube = 12 + 6 * np.sin(3 * u + 0.7) + 4 * np.cos(2 * v + u)
    big = 40 + 9 * np.cos(u + 0.3)
    pts = np.stack([(big + tube * np.cos(v)) * np.cos(u), (big + tube * np.cos(v)) * np.sin(u),
                    tube * np.sin(v) * 1.3], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, f


def binary_ply(v, f) -> bytes:
    """A binary PLY of a mesh, written by numpy alone (fast at millions of faces)."""
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    face = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    face["n"], face["i"] = 3, f
    return head + np.asarray(v, "<f4").tobytes() + face.tobytes()
