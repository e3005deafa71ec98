"""The review page: the models whose symmetry is a judgement call, and a person's decision.

One offline page for many models (``pimech review``). Per model it shows the
model (preview, PA frame) coloured by how far each point of the moved copy
lands from the surface under the group on offer — the "details" that group
ignores, in % of the diameter — with the moved copy beside it, the
statistics and margin of each choice, and one button per group offered
(``button[data-group]`` in an element with ``data-object-id``). A model that
carries colour is also drawn in its own colours and coloured by the colour
deviation (ΔE, :mod:`pimech.appearance`) of the moved copy: a person sees
which printed patch a group would move onto another colour.
``#save-overrides`` downloads the choices as a BOP ``models_info.json``
subset keyed by obj id (or by file stem for names that are not
``obj_NNNNNN``): give it back with ``--symmetries FILE``.
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .._open3d import load_open3d
from ..appearance import colour_difference, decision_spacing, linear_to_lab, linear_to_srgb8
from ..bop import object_number
from ..files import write_atomic
from ..geometry import Geometry
from ..preview import preview, read_preview
from ..symmetry.given import GivenSymmetries
from . import fill

#: Faces (or points) of a model on the review page: enough to see a handle,
#: light enough for a page of dozens of models.
REVIEW_FACES = 4000


def override_key(path: str | Path) -> str:
    """The key of a model in an overrides file: its obj id, else its file stem."""
    number = object_number(path)
    return str(number) if number is not None else Path(path).stem


def _b64(array: NDArray[Any], dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode()


def _distances(vertices: NDArray[np.float64], faces: NDArray[np.int64] | None,
               queries: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distances of ``queries`` to the preview surface (or to its points)."""
    o3d = load_open3d()
    if faces is None:
        return np.asarray(cKDTree(vertices).query(queries)[0], dtype=np.float64)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(queries.astype(np.float32))).numpy().astype(np.float64)


class _Colours:
    """The colour of a model at points given in its PA frame: the colour where each lands on the
    model's surface, read at the decision scale (:func:`pimech.appearance.decision_spacing`), or a
    point cloud's nearest point's."""

    def __init__(self, report: Any, geometry: Geometry) -> None:
        assert geometry.appearance is not None
        self.report, self.appearance = report, geometry.appearance
        self.points: cKDTree | None = None
        if geometry.faces is None:
            self.points = cKDTree(geometry.vertices)
            return
        o3d = load_open3d()
        self.level = geometry.appearance.levels(geometry.face_areas, decision_spacing(geometry.face_areas))
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(geometry.vertices.astype(np.float32)),
                                 o3d.core.Tensor(geometry.faces.astype(np.uint32)))
        self._tensor = o3d.core.Tensor

    def linear(self, points_pa: NDArray[np.float64]) -> NDArray[np.float32]:
        model = points_pa @ self.report.rotation.T + self.report.origin
        if self.points is not None:
            return self.appearance.corner_colours[np.asarray(self.points.query(model)[1]), 0]
        res = self.scene.compute_closest_points(self._tensor(model.astype(np.float32)))
        uv = res["primitive_uvs"].numpy().astype(np.float64)
        bary = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
        return self.appearance.linear(res["primitive_ids"].numpy().astype(np.int64), bary, self.level)


def _choice(report: Any, group: str, symmetries: dict[str, Any], vertices: NDArray[np.float64],
            faces: NDArray[np.int64] | None, colours: _Colours | None = None, **extra: Any) -> dict[str, Any]:
    """One group on offer: its BOP entry and the worst of its motions (the copy moved farthest, in shape
    and, where the model carries colour, in colour: ΔE / 100 counts as a diameter), drawn on the preview."""
    v, c = report.rotation, report.origin
    out: dict[str, Any] = {"group": group, "symmetries": symmetries, **extra}
    own = None if colours is None else linear_to_lab(colours.linear(vertices))
    worst, moved_worst, deviation, shift = -1.0, None, np.zeros(len(vertices)), np.zeros(len(vertices))
    for rot, point in GivenSymmetries.from_entry(symmetries).motions(c):
        r_pa, p_pa = v.T @ rot @ v, v.T @ point  # the motion in the PA frame (origin at c)
        moved = (vertices - p_pa) @ r_pa.T + p_pa
        d = _distances(vertices, faces, moved)
        de = np.zeros(len(vertices)) if colours is None or own is None else colour_difference(
            own, linear_to_lab(colours.linear(moved)))
        score = float(d.mean()) / report.diameter + float(de.mean()) / 100.0
        if score > worst:
            worst, moved_worst, deviation, shift = score, moved, d, de
    out["deviation"] = _b64(deviation / report.diameter, "<f4")
    out["moved"] = None if moved_worst is None else _b64(moved_worst, "<f4")
    out["mean"] = float(deviation.mean()) / report.diameter
    if colours is not None:
        out["colour_deviation"] = _b64(shift, "<f4")
        out["colour_mean"] = float(shift.mean())
    return out


def _longest_edge(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> float:
    corners = vertices[faces]
    return float(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max())


def review_entry(report: Any, geometry: Geometry, path: str | Path,
                 published: tuple[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """What the page draws for one model; ``published``: a published annotation's group and BOP
    entry, offered as one more choice (``pimech bop audit``)."""
    sym = report.require_symmetry()
    vertices, faces = read_preview(preview(geometry, report, REVIEW_FACES))
    # The colours are per vertex: long CAD triangles would smear a detail over a face.
    while faces is not None and 4 * len(faces) <= REVIEW_FACES and _longest_edge(vertices, faces) > \
            report.diameter / 30:
        vertices, faces = (np.asarray(a) for a in trimesh.remesh.subdivide(vertices, faces))
    colours = _Colours(report, geometry) if geometry.appearance is not None else None
    choices = [_choice(report, sym.name, report.bop_symmetries(), vertices, faces, colours, kind="reported",
                       reason=sym.reason)]
    choices += [_choice(report, a["group"], a["symmetries"], vertices, faces, colours, kind=a["kind"],
                        reason=a["reason"], margin=a["margin"], outside=a["outside"],
                        depth=None if a["depth"] is None else a["depth"] / report.diameter)
                for a in sym.alternatives]
    if published is not None and published[0] not in {c["group"] for c in choices}:
        choices.append(_choice(report, published[0], published[1], vertices, faces, colours, kind="published",
                               reason=f"the published annotation: {published[0]}"))
    return {"object_id": report.object_id, "key": override_key(path), "name": Path(path).name,
            "group": sym.name, "review": sym.review, "reason": sym.reason, "source": sym.source,
            "convention": sym.convention, "diameter": report.diameter, "vertices": _b64(vertices, "<f4"),
            "faces": None if faces is None else _b64(faces, "<i4"),
            "colours": None if colours is None else _b64(linear_to_srgb8(colours.linear(vertices)), "u1"),
            "choices": choices}


def render_review(entries: list[dict[str, Any]], summary: str | None = None) -> str:
    """The page, self-contained (scripts and data inlined); flagged models first. ``summary``
    replaces the count of flagged models at the top (an audit says what it found)."""
    ordered = sorted(entries, key=lambda e: (not e["review"], e["name"]))
    flagged = sum(e["review"] for e in ordered)
    title = f"pimech review · {flagged} of {len(ordered)} flagged" if summary is None else f"pimech · {summary}"
    return fill("review", title, {"models": ordered, "summary": summary})


def write_review(entries: list[dict[str, Any]], path: str | Path, summary: str | None = None) -> None:
    write_atomic(Path(path), render_review(entries, summary).encode("utf-8"))
