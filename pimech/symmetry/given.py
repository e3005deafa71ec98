"""Symmetries given by a person (annotation tools), instead of detected ones.

The input has BOP semantics, in the model file's units and frame: a
``models_info.json`` entry (or a DOPE-style ``model_info.json``) with
``symmetries_discrete`` (4×4 transforms ``x ↦ R x + t``, row-major 16 numbers
or nested rows, identity excluded) and ``symmetries_continuous``
(``{"axis": [3], "offset": [3]}``). pimech closes the set into a group,
names it, finds its fixed point nearest the centroid (the PA origin), frames
it exactly as a detected group (:mod:`pimech.symmetry.detect`), and measures
how well each given element holds (``symmetry.given`` in the report).
"""

from __future__ import annotations

import difflib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError
from ..rotations import axis_angle, nearest_rotation, rotation_angle, rotation_axis
from ..thresholds import thresholds
from .groups import close_group, name_of

if TYPE_CHECKING:
    from ..frame import Frame, FrameSelector
    from ..geometry import Geometry
    from ..options import AnalysisOptions
    from .result import SymmetryGroup



def _where(where: str | None) -> str:
    return where or "symmetries"


#: The keys of a BOP models_info.json entry; any other is refused.
ENTRY_KEYS = ("symmetries_discrete", "symmetries_continuous", "diameter", "min_x", "min_y", "min_z",
              "size_x", "size_y", "size_z")
#: More continuous axes than this mean nothing more (two already give SO3).
MAX_CONTINUOUS = 16
#: Given numbers beyond this are no model's (its square must stay finite).
MAX_COORDINATE = 1e100


def _check_keys(entry: dict[str, Any], where: str) -> None:
    unknown = [k for k in entry if k not in ENTRY_KEYS]
    if not unknown:
        return
    if all(isinstance(v, dict) for v in entry.values()):
        raise OptionError(where, f"is a mapping of {len(entry)} entries (keys {', '.join(list(entry)[:5])}), "
                                 "not one entry; give one entry, or name the object (obj_id)")
    close = difflib.get_close_matches(str(unknown[0]), ENTRY_KEYS, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise OptionError(where, f"unknown key {str(unknown[0])!r}{hint}; known: {', '.join(ENTRY_KEYS)}")


def _transform(m: Any, where: str) -> tuple[float, ...]:
    """A 4x4 rigid transform, row-major: a proper rotation and a finite translation."""
    try:
        arr = np.asarray(m, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        raise OptionError(where, "must be 16 numbers (a 4x4 transform)") from None
    if not np.all(np.isfinite(arr)) or np.abs(arr).max() > MAX_COORDINATE:
        raise OptionError(where, f"holds a number that is not finite or beyond {MAX_COORDINATE:g}")
    if np.abs(arr[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise OptionError(where, "is not a rigid transform (its last row must be 0 0 0 1)")
    r = arr[:3, :3]
    off = float(np.abs(r @ r.T - np.eye(3)).max())
    if off > thresholds.given_orthonormal:
        raise OptionError(where, f"its 3x3 part is not a rotation (R R^T differs from I by {off:.3g}, more than "
                                 f"{thresholds.given_orthonormal:g})")
    if np.linalg.det(r) <= 0:
        raise OptionError(where, "is not a proper rotation (a mirror is not a rigid motion)")
    return tuple(float(x) for x in arr.reshape(16))


def _axis(c: Any, where: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A continuous symmetry: a unit axis and a point on it."""
    try:
        axis = np.asarray(c["axis"], dtype=np.float64).reshape(3)
        offset = np.asarray(c.get("offset", [0, 0, 0]), dtype=np.float64).reshape(3)
    except (TypeError, ValueError, KeyError, AttributeError):
        raise OptionError(where, 'must be {"axis": [3 numbers], "offset": [3 numbers]}') from None
    extra = sorted(set(c) - {"axis", "offset"})
    if extra:
        raise OptionError(where, f"unknown key {extra[0]!r}; known: axis, offset")
    values = np.concatenate([axis, offset])
    if not np.all(np.isfinite(values)) or np.abs(values).max() > MAX_COORDINATE:
        raise OptionError(where, f"holds a number that is not finite or beyond {MAX_COORDINATE:g}")
    if np.linalg.norm(axis) < 1e-9:
        raise OptionError(where, "needs a non-zero axis")
    return (tuple(float(x) for x in axis / np.linalg.norm(axis)), tuple(float(x) for x in offset))


@dataclass(frozen=True)
class GivenSymmetries:
    """A parsed, validated symmetry set (model frame)."""

    discrete: tuple[tuple[float, ...], ...] = ()
    continuous: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...] = ()

    @classmethod
    def from_entry(cls, entry: Any, where: str | None = None) -> GivenSymmetries:
        """From one ``models_info.json`` / ``model_info.json`` entry.

        Keys other than BOP's are refused (a misspelt key would silently mean
        "no symmetry"), and so is a whole mapping of entries. At most
        ``given_max_order`` discrete and :data:`MAX_CONTINUOUS` continuous
        elements are read; each distinct one is kept once, in order.
        """
        where = _where(where)
        if isinstance(entry, GivenSymmetries):
            return entry
        if not isinstance(entry, dict):
            raise OptionError(where, "must be an object with symmetries_discrete and/or symmetries_continuous")
        _check_keys(entry, where)
        disc_raw = entry.get("symmetries_discrete", []) or []
        cont_raw = entry.get("symmetries_continuous", []) or []
        if not isinstance(disc_raw, list) or not isinstance(cont_raw, list):
            raise OptionError(where, "symmetries_discrete and symmetries_continuous must be lists")
        for name, raw, limit in (("symmetries_discrete", disc_raw, thresholds.given_max_order),
                                 ("symmetries_continuous", cont_raw, MAX_CONTINUOUS)):
            if len(raw) > limit:
                raise OptionError(f"{where}: {name}", f"has {len(raw)} elements; at most {limit} are read")
        discrete = [_transform(m, f"{where}: symmetries_discrete[{k}]") for k, m in enumerate(disc_raw)]
        continuous = [_axis(c, f"{where}: symmetries_continuous[{k}]") for k, c in enumerate(cont_raw)]
        return cls(tuple(dict.fromkeys(discrete)), tuple(dict.fromkeys(continuous)))

    @classmethod
    def from_file(cls, path: str | Path, obj_id: int | None = None, stem: str | None = None) -> GivenSymmetries:
        """From a BOP ``models_info.json`` (entry ``obj_id``, else ``stem``) or a single-entry file."""
        where = str(path)
        return cls.from_document(_read_json(path), where, obj_id, stem)

    @classmethod
    def from_document(cls, doc: Any, where: str, obj_id: int | None = None, stem: str | None = None
                      ) -> GivenSymmetries:
        if isinstance(doc, dict) and ("symmetries_discrete" in doc or "symmetries_continuous" in doc):
            return cls.from_entry(doc, where)
        table = _entries(doc, where)
        key = _key_of(table, obj_id, stem)
        if key is not None:
            return cls.from_entry(table[key], f"{where}: {key}")
        if obj_id is None and stem is None:
            if len(table) != 1:
                raise OptionError(where, f"holds {len(table)} objects; name the object (obj_id)")
            return cls.from_entry(next(iter(table.values())), f"{where}: {next(iter(table))}")
        wanted = " or ".join(repr(k) for k in (None if obj_id is None else str(obj_id), stem) if k is not None)
        raise OptionError(where, f"has no entry for object {wanted} (found {', '.join(sorted(table)[:20])})")

    @staticmethod
    def table_from_file(path: str | Path) -> dict[str, GivenSymmetries]:
        """Every entry of a ``models_info.json`` subset (keys: obj ids or file stems), validated."""
        where = str(path)
        table = _entries(_read_json(path), where)
        return {key: GivenSymmetries.from_entry(entry, f"{where}: {key}") for key, entry in table.items()}

    def key(self) -> dict[str, Any]:
        """JSON form, rounded to 1e-9 so that re-serialised files keep their id."""
        return {"symmetries_discrete": [[round(x, 9) for x in m] for m in self.discrete],
                "symmetries_continuous": [{"axis": [round(x, 9) for x in a], "offset": [round(x, 9) for x in o]}
                                          for a, o in self.continuous]}

    @classmethod
    def from_key(cls, d: dict[str, Any]) -> GivenSymmetries:
        return cls.from_entry(d)

    def motions(self, origin: NDArray[np.float64], angles_deg: tuple[float, ...] = (41.0, 137.0, 253.0),
                ) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Every element as a rotation about a point, for re-measuring it.

        Returns ``(R, p - origin)`` pairs (``x ↦ R (x - p) + p``): one per
        discrete transform (``p`` its fixed point nearest the model origin), and
        one per angle of ``angles_deg`` about each continuous axis (angles that
        are no divisor of 360°, so no finite subgroup passes for the axis).
        """
        from .refine import Line

        origin = np.asarray(origin, dtype=np.float64)
        out = []
        for rot, t in self.transforms():
            fixed = np.linalg.lstsq(np.eye(3) - rot, t, rcond=1e-10)[0]
            out.append((rot, fixed - origin))
        for axis, offset in self.continuous:
            line = Line(np.asarray(axis), np.asarray(offset) - origin)
            rots, points = line.rotations(np.radians(angles_deg))
            out += list(zip(rots, points, strict=True))
        return out

    def transforms(self) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        out = []
        for m in self.discrete:
            arr = np.asarray(m).reshape(4, 4)
            out.append((nearest_rotation(arr[:3, :3]), arr[:3, 3].copy()))
        return out


def _read_json(path: str | Path) -> Any:
    from ..io import read_file

    where = str(path)
    text = read_file(path, limit=64 * 1024 * 1024, where=where, error=OptionError)
    try:
        return json.loads(text)
    except RecursionError:
        raise OptionError(where, "JSON is nested too deeply") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise OptionError(where, f"invalid JSON ({str(exc)[:80]})") from None


def _entries(doc: Any, where: str) -> dict[str, Any]:
    """A ``models_info.json`` mapping's entries; an entry without symmetries is no symmetry (``C1``)."""
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise OptionError(where, "expected a models_info.json mapping or one entry with "
                                 "symmetries_discrete / symmetries_continuous")
    return doc


def _key_of(table: dict[str, Any], obj_id: int | None, stem: str | None) -> str | None:
    """The key of a model's entry in ``table``: its obj id, else its file stem; ``None`` when it has none."""
    for key in (None if obj_id is None else str(obj_id), stem):
        if key is not None and key in table:
            return key
    return None


def override_for(table: dict[str, GivenSymmetries] | None, obj_id: int | None, stem: str) -> GivenSymmetries | None:
    """The entry of ``table`` for a model: by obj id, else by file stem; ``None`` when it has none."""
    key = _key_of(table or {}, obj_id, stem)
    return None if key is None else (table or {})[key]


def _check_near(transforms: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]], centroid: NDArray[np.float64],
                diameter: float) -> None:
    """Refuse a given axis that passes farther than ``given_max_offset`` diameters from the centroid."""
    limit = thresholds.given_max_offset * diameter
    distances = []
    for r, t in transforms:
        # The point of the transform's axis nearest the centroid (minimum-norm least squares).
        local = t - (np.eye(3) - r) @ centroid
        if np.allclose(r, np.eye(3), atol=thresholds.given_closure_atol):
            distances.append(float(np.linalg.norm(local)))  # a pure translation moves every point by |t|
        else:
            distances.append(float(np.linalg.norm(np.linalg.lstsq(np.eye(3) - r, local, rcond=1e-10)[0])))
    distances += [float(np.linalg.norm((np.eye(3) - np.outer(a, a)) @ (o - centroid))) for a, o in conts]
    names = [f"symmetries_discrete[{k}]" for k in range(len(transforms))]
    names += [f"symmetries_continuous[{k}]" for k in range(len(conts))]
    for name, far in zip(names, distances, strict=True):
        if not far <= limit:
            raise OptionError(f"symmetries: {name}", f"its axis passes {far:.3g} from the model's centroid, more "
                                                     f"than {thresholds.given_max_offset:g} diameter "
                                                     f"({limit:.3g}): wrong units or frame?")


def _fixed_point(transforms: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                 conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]], centroid: NDArray[np.float64],
                 diameter: float) -> NDArray[np.float64]:
    """The point fixed by every given element nearest the centroid, relative to it.

    ``(I − R) p = t`` for every transform, ``p`` on every continuous axis:
    least squares in ``p − c``, minimum norm.
    """
    rows, rhs = [], []
    for r, t in transforms:
        rows.append(np.eye(3) - r)
        rhs.append(t - (np.eye(3) - r) @ centroid)
    for a, o in conts:
        proj = np.eye(3) - np.outer(a, a)
        rows.append(proj)
        rhs.append(proj @ (o - centroid))
    if not rows:
        return np.zeros(3)
    a_mat, b_vec = np.concatenate(rows), np.concatenate(rhs)
    delta = np.asarray(np.linalg.lstsq(a_mat, b_vec, rcond=1e-10)[0], dtype=np.float64)
    residual = float(np.abs(a_mat @ delta - b_vec).max())
    if residual > thresholds.given_fixed_point * diameter:
        raise OptionError("symmetries", f"the given transforms share no fixed point (off by {residual:.3g}, "
                                        f"more than {thresholds.given_fixed_point:g} of the diameter)")
    return delta


def _closed_group(rotations: list[NDArray[np.float64]], conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]]
                  ) -> tuple[str, list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """``(name, elements, continuous axes)`` of the group the given elements generate."""
    if len(conts) >= 2 and any(abs(float(conts[0][0] @ a)) < 1 - 1e-6 for a, _ in conts[1:]):
        return "SO3", [np.eye(3)], [np.eye(3)[i] for i in range(3)]
    if conts:
        axis = conts[0][0]
        # With a continuous axis only a flip of the axis adds anything (D_inf).
        flips = [r for r in rotations if float((r @ axis) @ axis) < -0.5]
        elements = [np.eye(3)] + ([axis_angle(rotation_axis(flips[0]), np.pi)] if flips else [])
        return name_of(elements, [axis]), elements, [axis]
    closed = close_group(rotations, limit=thresholds.given_max_order, atol=thresholds.given_closure_atol)
    if closed is None:
        raise OptionError("symmetries", f"the given rotations generate more than {thresholds.given_max_order} "
                                        "elements: they do not form a finite group")
    return name_of(closed, []), closed, []


def _framed(det: Any, name: str, elements: list[NDArray[np.float64]], axes: list[NDArray[np.float64]],
            origin: NDArray[np.float64]) -> tuple[SymmetryGroup, Frame]:
    """The group framed the way detection frames a detected one."""
    from .refine import Line
    from .search import Verdict

    det.tests = []
    if name in ("SO3", "C1"):
        return det.group(name, elements, axes if name == "SO3" else [], det.v, origin)
    if axes:
        main = Verdict(Line(axes[0], origin), "continuous", None)
        flip = None if len(elements) == 1 else Verdict(Line(rotation_axis(elements[1]), origin), "discrete", 2)
        return det.axial(main, flip)
    if name in ("T", "O", "I"):
        return det.group(name, elements, [], det._polyhedral_frame(elements), origin)
    if name == "D2":
        dirs = nearest_rotation(np.stack([rotation_axis(e) for e in elements[1:4]], axis=1))
        return det.group("D2", elements, [], det._d2_frame(dirs), origin)
    n = int(name[1:])
    angles = rotation_angle(np.array(elements[1:]))
    u = rotation_axis(elements[1 + int(np.argmin(np.abs(angles - 2 * np.pi / n)))])
    flip = None
    if name.startswith("D"):
        flip_el = next(e for e in elements[1:] if abs(float(rotation_axis(e) @ u)) < 1e-3)
        flip = Verdict(Line(rotation_axis(flip_el), origin), "discrete", 2)
    return det.axial(Verdict(Line(u, origin), "discrete", n), flip)


def _measured(det: Any, transforms: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
              conts: list[tuple[NDArray[np.float64], NDArray[np.float64]]], centroid: NDArray[np.float64]
              ) -> list[dict[str, Any]]:
    """How well each given element holds on the model (the rule's statistics and margin)."""
    from .refine import Line

    measured = []
    for k, (r, t) in enumerate(transforms):
        # x ↦ R x + t (local) is R about its fixed point; measure it as given.
        local = t + r @ centroid - centroid
        fixed = np.asarray(np.linalg.lstsq(np.eye(3) - r, local, rcond=1e-10)[0], dtype=np.float64)
        stats = det.rule.statistics(det.oracle.deviations(r[None], fixed[None], "fine"))
        margin = float(det.rule.margin(stats)[0])
        measured.append({"element": f"symmetries_discrete[{k}]", "mean": float(stats.mean[0]),
                         "outside": float(stats.outside[0]), "margin": margin, "holds": margin > 0})
    for k, (a, o) in enumerate(conts):
        rot, cen = Line(a, o - centroid).rotations(np.radians(np.array(thresholds.generic_angles_deg)))
        stats = det.rule.statistics(det.oracle.deviations(rot, cen, "fine"))
        margins = det.rule.margin(stats)
        worst = int(np.argmin(margins))
        measured.append({"element": f"symmetries_continuous[{k}]", "mean": float(stats.mean[worst]),
                         "outside": float(stats.outside[worst]), "margin": float(margins[worst]),
                         "holds": bool(margins.min() > 0)})
    return measured


def apply_given(geometry: Geometry, frame: Frame, selector: FrameSelector, diameter: float,
                options: AnalysisOptions) -> tuple[SymmetryGroup, Frame]:
    """The given group in the PA frame that follows it, with each element measured."""
    from dataclasses import replace

    from .detect import Problem, _Detection

    given = options.symmetries
    assert given is not None
    problem = Problem.create(geometry, frame, selector, diameter, options.tolerance, options.angle_step_deg,
                             options.max_fold)
    det = _Detection(problem, problem.rule(options.detail_area))
    centroid = frame.centroid
    transforms = given.transforms()
    conts = [(np.asarray(a, dtype=np.float64), np.asarray(o, dtype=np.float64)) for a, o in given.continuous]
    _check_near(transforms, conts, centroid, diameter)
    origin = _fixed_point(transforms, conts, centroid, diameter)  # local, like the detector's lines
    name, elements, axes = _closed_group([r for r, _ in transforms], conts)
    group, new_frame = _framed(det, name, elements, axes, origin)
    measured = _measured(det, transforms, conts, centroid)
    return replace(group, source="given", given=measured, reason="given by a person"), new_frame
