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

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError, PimechWarning
from ..io import read_file
from ..rotations import nearest_rotation
from ..thresholds import thresholds
from .lines import Line


def _where(where: str | None) -> str:
    return where or "symmetries"


#: The keys of a BOP models_info.json entry that pimech reads (the size keys are read and not used).
ENTRY_KEYS = ("symmetries_discrete", "symmetries_continuous", "diameter", "min_x", "min_y", "min_z",
              "size_x", "size_y", "size_z")
#: The keys of a continuous symmetry.
AXIS_KEYS = ("axis", "offset")
#: More continuous axes than this mean nothing more (two already give SO3).
MAX_CONTINUOUS = 16
#: Given numbers beyond this are no model's (its square must stay finite).
MAX_COORDINATE = 1e100


def _edits(a: str, b: str) -> int:
    """Levenshtein distance, with a transposition of neighbours as one edit."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        row = [i] + [0] * len(b)
        for j, cb in enumerate(b, 1):
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (ca != cb))
            if i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                row[j] = min(row[j], prev2[j - 2] + 1)
        prev2, prev = prev, row
    return prev[-1]


def misspelt(key: str, known: tuple[str, ...]) -> str | None:
    """The known key that ``key`` is a misspelling of, or ``None``.

    A misspelling is at most one edit per four characters (at least one) away
    from a known key: ``ofset`` and ``symmetries_discret`` are, while the keys
    other tools write beside the symmetries (DOPE's ``align_axes``, an
    exporter's ``max_x``) are not, and are ignored.
    """
    distance, nearest = min((_edits(key.lower(), k), k) for k in known)
    return nearest if distance <= max(1, len(key) // 4) else None


def _foreign_keys(entry: dict[str, Any], known: tuple[str, ...], where: str) -> tuple[str, ...]:
    """The keys of ``entry`` that pimech does not read; a misspelt known key is refused."""
    unknown = tuple(str(k) for k in entry if k not in known)
    for key in unknown:
        near = misspelt(key, known)
        if near is not None:
            raise OptionError(where, f"unknown key {key!r} (did you mean {near!r}?); known: {', '.join(known)}")
    return unknown


def _check_entry(entry: dict[str, Any], where: str) -> tuple[str, ...]:
    """The ignored keys of one entry; a whole mapping of entries is refused."""
    if entry and not any(k in ENTRY_KEYS for k in entry) and all(isinstance(v, dict) for v in entry.values()):
        raise OptionError(where, f"is a mapping of {len(entry)} entries (keys {', '.join(list(entry)[:5])}), "
                                 "not one entry; give one entry, or name the object (obj_id)")
    return _foreign_keys(entry, ENTRY_KEYS, where)


def warn_ignored(ignored: tuple[str, ...], where: str, entries: int = 1) -> None:
    """One :class:`~pimech.errors.PimechWarning` naming the keys pimech did not read."""
    if not ignored:
        return
    names = ", ".join(repr(k) for k in dict.fromkeys(ignored))
    count = f" (in {entries} entries)" if entries > 1 else ""
    warnings.warn(PimechWarning(f"{where}: ignored key{'s' if len(set(ignored)) > 1 else ''} {names}{count}: "
                                f"pimech reads {', '.join(ENTRY_KEYS)}"), stacklevel=3)


def _numbers(value: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """JSON numbers of ``shape``, flat or in rows; a string or a boolean is no number (numpy would
    read ``"1"`` and ``true`` as 1 without a word)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf" or arr.size != int(np.prod(shape)) or \
            any(type(x) is bool for x in np.ravel(np.asarray(value, dtype=object))):
        raise ValueError("not numbers")
    return arr.astype(np.float64).reshape(shape)


def _transform(m: Any, where: str) -> tuple[float, ...]:
    """A 4x4 rigid transform, row-major: a proper rotation and a finite translation."""
    try:
        arr = _numbers(m, (4, 4))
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
    if isinstance(c, dict):
        _foreign_keys(c, AXIS_KEYS, where)  # another tool's extra keys mean nothing here
    try:
        axis = _numbers(c["axis"], (3,))
        offset = _numbers(c.get("offset", [0, 0, 0]), (3,))
    except (TypeError, ValueError, KeyError, AttributeError):
        raise OptionError(where, 'must be {"axis": [3 numbers], "offset": [3 numbers]}') from None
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
    #: Keys of the entry that pimech did not read (written by another tool); not part of the set.
    ignored: tuple[str, ...] = field(default=(), compare=False)

    @classmethod
    def from_entry(cls, entry: Any, where: str | None = None) -> GivenSymmetries:
        """From one ``models_info.json`` / ``model_info.json`` entry.

        A key that is a misspelling of one pimech reads is refused with "did
        you mean" (a misspelt key would silently mean "no symmetry"); any
        other key is another tool's (DOPE's ``align_axes``) and is ignored
        with one :class:`~pimech.errors.PimechWarning` naming it. A whole
        mapping of entries is refused. At most
        ``given_max_order`` discrete and :data:`MAX_CONTINUOUS` continuous
        elements are read; each distinct one is kept once, in order.
        """
        if isinstance(entry, GivenSymmetries):
            return entry  # parsed (and warned about) already
        parsed = cls._parse(entry, _where(where))
        warn_ignored(parsed.ignored, _where(where))
        return parsed

    @classmethod
    def _parse(cls, entry: Any, where: str) -> GivenSymmetries:
        if isinstance(entry, GivenSymmetries):
            return entry
        if not isinstance(entry, dict):
            raise OptionError(where, "must be an object with symmetries_discrete and/or symmetries_continuous")
        ignored = _check_entry(entry, where)
        disc_raw = entry.get("symmetries_discrete", [])
        cont_raw = entry.get("symmetries_continuous", [])
        if not isinstance(disc_raw, list) or not isinstance(cont_raw, list):
            raise OptionError(where, "symmetries_discrete and symmetries_continuous must be lists")
        for name, raw, limit in (("symmetries_discrete", disc_raw, thresholds.given_max_order),
                                 ("symmetries_continuous", cont_raw, MAX_CONTINUOUS)):
            if len(raw) > limit:
                raise OptionError(f"{where}: {name}", f"has {len(raw)} elements; at most {limit} are read")
        discrete = [_transform(m, f"{where}: symmetries_discrete[{k}]") for k, m in enumerate(disc_raw)]
        continuous = [_axis(c, f"{where}: symmetries_continuous[{k}]") for k, c in enumerate(cont_raw)]
        return cls(tuple(dict.fromkeys(discrete)), tuple(dict.fromkeys(continuous)), ignored)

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
        parsed = {key: GivenSymmetries._parse(entry, f"{where}: {key}") for key, entry in table.items()}
        ignored = [k for entry in parsed.values() for k in entry.ignored]
        warn_ignored(tuple(ignored), where, sum(bool(e.ignored) for e in parsed.values()))
        return parsed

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
