"""A labelled corpus of synthetic objects whose annotation is known.

Each family is a kind of object as people annotate it for pose estimation:

* **details** that annotators ignore — holes, notches, chamfers, lettering,
  threads, shallow grooves, a seam — keep the group of the body they sit on;
* **features** that annotators do not ignore — handles, spouts, caps off the
  axis, screw heads, grips, a plate at one end, the near-square sides of a box
  that is not square — lower it.

Every family comes in two proportions (``variant`` 0 and 1) and any size, and
every shape in three representations: a clean mesh, a noisy point cloud, and
a scan-like mesh (subdivided to 10–20k faces, vertex noise). The expected
group is the annotation: what a person labelling a dataset would write, not
what a tolerance happens to accept. Booleans are exact (``manifold3d``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import fast_simplification
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

Builder = Callable[[int], trimesh.Trimesh]


def _union(*parts: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.union(list(parts), engine="manifold")


def _minus(body: trimesh.Trimesh, *cuts: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([body, *cuts], engine="manifold")


def _at(m: trimesh.Trimesh, offset=(0.0, 0.0, 0.0), euler: str = "", angles=()) -> trimesh.Trimesh:
    m = m.copy()
    if euler:
        t = np.eye(4)
        t[:3, :3] = Rotation.from_euler(euler, angles, degrees=True).as_matrix()
        m.apply_transform(t)
    m.apply_translation(offset)
    return m


def _cyl(r: float, h: float, sections: int = 96) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=r, height=h, sections=sections)


def _box(a: float, b: float, c: float) -> trimesh.Trimesh:
    return trimesh.creation.box((a, b, c))


def _prism(n: int, r: float, h: float) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=r, height=h, sections=n)


# ------------------------------------------------------------------ details
def can_with_seam(v: int) -> trimesh.Trimesh:
    r, h = (20.0, 50.0) if v == 0 else (15.0, 80.0)
    seam = _box(1.2, 0.6, h * 0.96)
    return _union(_cyl(r, h), _at(seam, (r + 0.1, 0, 0)))


def tube_with_hole(v: int) -> trimesh.Trimesh:
    r, h = (10.0, 40.0) if v == 0 else (14.0, 22.0)
    body = _minus(_cyl(r, h), _cyl(0.6 * r, h * 1.1))
    drill = _at(_cyl(0.09 * r, 3 * r, 24), (r, 0, 0), "y", [90])
    return _minus(body, drill)


def nut_with_chamfer(v: int) -> trimesh.Trimesh:
    r, h = (10.0, 8.0) if v == 0 else (10.0, 14.0)
    body = _minus(_prism(6, r, h), _cyl(0.5 * r, h * 1.2))
    # Chamfers: a double cone cut at both ends keeps D6 exactly.
    cone = trimesh.creation.cone(radius=1.6 * r, height=1.6 * r, sections=96)
    keep = _union(_at(cone, (0, 0, -0.8 * r - h / 2 + 0.9 * r)),
                  _at(cone, (0, 0, 0.8 * r + h / 2 - 0.9 * r), "x", [180]))
    body = trimesh.boolean.intersection([body, keep], engine="manifold")
    notch = _at(_box(0.12 * r, 0.12 * r, 0.12 * r), (0.87 * r, 0, h / 2))
    return _minus(body, notch)


def box_with_lettering(v: int) -> trimesh.Trimesh:
    a, b, c = (60.0, 40.0, 20.0) if v == 0 else (30.0, 80.0, 45.0)
    letters = [_at(_box(0.04 * a, 0.18 * b, 0.01 * c), (x * a, 0, c / 2 + 0.004 * c))
               for x in (-0.2, -0.1, 0.0, 0.12, 0.25)]
    return _union(_box(a, b, c), *letters)


def shaft_with_grooves(v: int) -> trimesh.Trimesh:
    r, h = (6.0, 60.0) if v == 0 else (12.0, 40.0)
    grooves = [_at(_minus(_cyl(1.2 * r, 0.04 * h), _cyl(0.97 * r, 0.05 * h)), (0, 0, z * h))
               for z in (-0.3, -0.1, 0.2)]
    return _minus(_cyl(r, h), *grooves)


def bolt_thread(v: int) -> trimesh.Trimesh:
    """A threaded rod: shallow grooves tilted like a thread's turns."""
    r, h = (5.0, 50.0) if v == 0 else (8.0, 30.0)
    turns = 12
    lead = np.degrees(np.arctan(h / turns / (2 * np.pi * r)))
    cuts = [_at(_minus(_cyl(1.3 * r, 0.5 * h / turns), _cyl(0.94 * r, 0.6 * h / turns)),
                (0, 0, -0.45 * h + 0.9 * h * k / (turns - 1)), "x", [lead])
            for k in range(turns)]
    return _minus(_cyl(r, h), *cuts)


def plate_with_holes(v: int) -> trimesh.Trimesh:
    a, t = (40.0, 5.0) if v == 0 else (60.0, 12.0)
    holes = [_at(_cyl(0.06 * a, 3 * t, 32), (x * a, y * a, 0)) for x in (-0.35, 0.35) for y in (-0.35, 0.35)]
    extra = _at(_cyl(0.025 * a, 3 * t, 24), (0.1 * a, 0.22 * a, 0))
    return _minus(_box(a, a, t), *holes, extra)


def rim_with_spokes(v: int) -> trimesh.Trimesh:
    """A wheel whose five openings are structure (C5 with its hub on one side)."""
    r, t = (30.0, 8.0) if v == 0 else (30.0, 16.0)
    openings = [_at(_cyl(0.22 * r, 3 * t, 48), (0.55 * r * np.cos(a), 0.55 * r * np.sin(a), 0))
                for a in 2 * np.pi * np.arange(5) / 5 + 0.3]
    disk = _minus(_cyl(r, t), *openings)
    hub = _at(_cyl(0.25 * r, t), (0, 0, t * 0.9))
    return _union(disk, hub)


def turned_part_with_holes(v: int) -> trimesh.Trimesh:
    """A turned part with a shoulder, radial holes, edge notches and an axial slot on every side:
    C_inf up to details (10-15 % of the surface), as T-LESS and ITODD parts are annotated."""
    r, h = (15.0, 40.0) if v == 0 else (10.0, 50.0)
    body = _union(_cyl(r, h), _at(_cyl(1.25 * r, 0.2 * h), (0, 0, -0.4 * h)))
    cuts = []
    for k, (angle, z) in enumerate(((0.0, 0.15), (130.0, -0.05), (250.0, 0.25))):
        a = np.radians(angle)
        drill = _cyl((0.12 + 0.02 * k) * r, 3 * r, 24)
        cuts.append(_at(drill, (r * np.cos(a), r * np.sin(a), z * h), "zy", [angle, 90]))
    for angle in (60.0, 200.0, 310.0):  # notches in the top edge
        a = np.radians(angle)
        cuts.append(_at(_box(0.25 * r, 0.25 * r, 0.12 * h), (r * np.cos(a), r * np.sin(a), 0.5 * h), "z", [angle]))
    slot = _box(0.16 * r, 0.3 * r, 0.45 * h)  # an axial slot, half way round from the first hole
    cuts.append(_at(slot, (-r, 0, 0.1 * h)))
    return _minus(body, *cuts)


def shaft_with_keyway(v: int) -> trimesh.Trimesh:
    """A shaft with one keyway cut into one side: D_inf up to the keyway (the flip through it keeps it)."""
    r, h = (8.0, 60.0) if v == 0 else (12.0, 45.0)
    key = _box(0.35 * r, 0.3 * r, 0.45 * h)
    return _minus(_cyl(r, h), _at(key, (r - 0.1 * r, 0, 0)))


# ----------------------------------------------------------------- features
def mug(v: int) -> trimesh.Trimesh:
    r, h, handle = (20.0, 50.0, (8.0, 6.0, 26.0)) if v == 0 else (30.0, 60.0, (14.0, 10.0, 36.0))
    foot = _at(_cyl(1.15 * r, 0.08 * h), (0, 0, -0.46 * h))
    return _union(_cyl(r, h), foot, _at(_box(*handle), (r + handle[0] / 2 - 0.5, 0, 0)))


def watering_can(v: int) -> trimesh.Trimesh:
    r, h = (30.0, 60.0) if v == 0 else (25.0, 70.0)
    spout = _at(_cyl(0.12 * r, 1.6 * r, 32), (1.3 * r, 0, 0.1 * h), "y", [55])
    handle = _at(_box(0.25 * r, 0.2 * r, 0.6 * h), (-1.1 * r, 0, 0.1 * h))
    return _union(_cyl(r, h), spout, handle)


def bottle_with_off_axis_cap(v: int) -> trimesh.Trimesh:
    r, h = (25.0, 80.0) if v == 0 else (18.0, 100.0)
    cap = _at(_cyl(0.25 * r, 0.15 * h, 48), (0.5 * r, 0, h / 2 + 0.07 * h))
    return _union(_cyl(r, h), cap)


def screw_with_head(v: int) -> trimesh.Trimesh:
    r, h, head = (2.0, 30.0, (4.0, 3.0)) if v == 0 else (4.0, 40.0, (6.5, 4.0))
    return _union(_cyl(r, h, 48), _at(_cyl(head[0], head[1], 48), (0, 0, h / 2 + head[1] / 2 - 0.2)))


def bottle_with_grip(v: int) -> trimesh.Trimesh:
    r, h, grip = (25.0, 90.0, (10.0, 18.0, 40.0)) if v == 0 else (20.0, 70.0, (6.0, 25.0, 30.0))
    return _union(_cyl(r, h), _at(_box(*grip), (r + grip[0] / 2 - 1.0, 0, 0.2 * h)))


def box_with_end_plate(v: int) -> trimesh.Trimesh:
    """A square bar with a thinner square plate on top, turned: C4 only."""
    a, c, turn = (12.0, 30.0, 20.0) if v == 0 else (20.0, 30.0, 30.0)
    plate = _at(_box(0.83 * a, 0.83 * a, 0.1 * c), (0, 0, c / 2 + 0.05 * c - 0.01), "z", [turn])
    return _union(_box(a, a, c), plate)


def near_square_box(v: int) -> trimesh.Trimesh:
    """A box whose two sides differ by 6–10 %: D2, not D4 (a foam brick)."""
    a, b, c = (50.0, 53.0, 75.0) if v == 0 else (40.0, 44.0, 20.0)
    return _box(a, b, c)


def scissors(v: int) -> trimesh.Trimesh:
    """Two crossed blades (a near 2-fold shape) with grips of different sizes."""
    length, w = (100.0, 8.0) if v == 0 else (80.0, 10.0)
    blade = _box(length, w, 2.0)
    a = _at(blade, (0, 0, 1.0), "z", [12])
    b = _at(blade, (0, 0, -1.0), "z", [-12])
    small = _minus(_cyl(12.0, 4.0), _cyl(8.0, 5.0))
    large = _at(_minus(_cyl(16.0, 4.0), _cyl(10.0, 5.0)), (0, 0, 0), "", ())
    tip = 0.5 * length
    ga = _at(small, (-tip * np.cos(np.radians(12)), -tip * np.sin(np.radians(12)) - 6, 1.0))
    gb = _at(large, (-tip * np.cos(np.radians(12)), tip * np.sin(np.radians(12)) + 10, -1.0))
    return _union(a, b, ga, gb)


def jug_with_two_handles(v: int) -> trimesh.Trimesh:
    """A jug with a large handle and a small grip on the opposite side: C1 (the deviations balance
    about the axis, but each stands out on its own side)."""
    r, h = (25.0, 60.0) if v == 0 else (20.0, 80.0)
    big = _at(_box(10.0, 8.0, 0.5 * h), (r + 4.5, 0, 0))
    small = _at(_box(5.0, 4.0, 0.15 * h), (-r - 2.0, 0, 0.2 * h))
    foot = _at(_cyl(1.12 * r, 0.08 * h), (0, 0, -0.46 * h))
    return _union(_cyl(r, h), foot, big, small)


def tube_with_window(v: int) -> trimesh.Trimesh:
    """A tube with a large window cut into one side, off the middle: C1 (a cable guide, a sleeve)."""
    r, h = (20.0, 60.0) if v == 0 else (15.0, 70.0)
    tube = _minus(_cyl(r, h), _cyl(0.85 * r, 1.1 * h))
    window = _at(_box(0.8 * r, 1.1 * r, 0.4 * h), (r, 0, 0.2 * h))
    return _minus(tube, window)


@dataclass(frozen=True)
class Family:
    """A kind of object and its annotation."""

    name: str
    build: Builder
    group: str
    #: ``"detail"``: its small deviations are to be ignored; ``"feature"``: not.
    role: str


FAMILIES: tuple[Family, ...] = (
    Family("can_with_seam", can_with_seam, "D_inf", "detail"),
    Family("tube_with_hole", tube_with_hole, "D_inf", "detail"),
    Family("nut_with_chamfer", nut_with_chamfer, "D6", "detail"),
    Family("box_with_lettering", box_with_lettering, "D2", "detail"),
    Family("shaft_with_grooves", shaft_with_grooves, "D_inf", "detail"),
    Family("bolt_thread", bolt_thread, "D_inf", "detail"),
    Family("plate_with_holes", plate_with_holes, "D4", "detail"),
    Family("rim_with_spokes", rim_with_spokes, "C5", "detail"),
    Family("turned_part_with_holes", turned_part_with_holes, "C_inf", "detail"),
    Family("shaft_with_keyway", shaft_with_keyway, "D_inf", "detail"),
    Family("mug", mug, "C1", "feature"),
    Family("watering_can", watering_can, "C1", "feature"),
    Family("bottle_with_off_axis_cap", bottle_with_off_axis_cap, "C1", "feature"),
    Family("screw_with_head", screw_with_head, "C_inf", "feature"),
    Family("bottle_with_grip", bottle_with_grip, "C1", "feature"),
    Family("box_with_end_plate", box_with_end_plate, "C4", "feature"),
    Family("near_square_box", near_square_box, "D2", "feature"),
    Family("scissors", scissors, "C1", "feature"),
    Family("jug_with_two_handles", jug_with_two_handles, "C1", "feature"),
    Family("tube_with_window", tube_with_window, "C1", "feature"),
)

REPRESENTATIONS = ("mesh", "cloud", "scan")
#: Cloud noise and scan vertex noise, fractions of the diameter.
CLOUD_NOISE = 0.003
SCAN_NOISE = 0.002


def diameter_of(m: trimesh.Trimesh) -> float:
    return float(np.linalg.norm(m.bounds[1] - m.bounds[0]))


def _scan_mesh(m: trimesh.Trimesh, d: float) -> trimesh.Trimesh:
    """The surface with even triangles, 10–20k of them (edge collapse stalls on a CAD model's fans,
    so the edge length is chosen instead)."""
    faces = 0
    for k in (40, 34, 29, 25, 21, 18, 15, 13, 11, 9, 7):
        v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=d / k, max_iter=16)
        faces = len(f)
        if faces <= 20_000:
            break
    while len(f) < 10_000:
        v, f = trimesh.remesh.subdivide(v, f)
    scan = trimesh.Trimesh(v, f, process=True)
    if len(scan.faces) > 20_000:
        v, f = fast_simplification.simplify(np.asarray(scan.vertices), np.asarray(scan.faces, dtype=np.int32),
                                            target_count=16_000)
        scan = trimesh.Trimesh(v, f, process=True)
    return scan


def represent(m: trimesh.Trimesh, representation: str, seed: int = 0):
    """``(vertices, faces)`` of a mesh or scan, or ``(n, 3)`` points of a cloud."""
    rng = np.random.default_rng(seed)
    d = diameter_of(m)
    if representation == "mesh":
        return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    if representation == "cloud":
        points, _ = trimesh.sample.sample_surface(m, 20_000, seed=seed)
        return np.asarray(points) + rng.normal(scale=CLOUD_NOISE * d, size=points.shape)
    if representation == "scan":
        scan = _scan_mesh(m, d)
        noise = rng.normal(scale=SCAN_NOISE * d, size=len(scan.vertices))
        vertices = scan.vertices + scan.vertex_normals * noise[:, None]
        return np.asarray(vertices, float), np.asarray(scan.faces, np.int64)
    raise ValueError(representation)


@dataclass(frozen=True)
class Sample:
    family: Family
    variant: int
    scale: float
    representation: str

    @property
    def name(self) -> str:
        return f"{self.family.name}/{self.variant}/x{self.scale:g}/{self.representation}"

    def shape(self, seed: int = 0):
        m = self.family.build(self.variant)
        m.apply_scale(self.scale)
        return represent(m, self.representation, seed)


def samples(scales: tuple[float, ...] = (1.0,), representations: tuple[str, ...] = REPRESENTATIONS,
            families: tuple[Family, ...] = FAMILIES) -> Iterator[Sample]:
    for family in families:
        for variant in (0, 1):
            for scale in scales:
                for representation in representations:
                    yield Sample(family, variant, scale, representation)
