"""Pose records as JSON: a list of BOP records ``{"cam_R_m2c": [9], "cam_t_m2c": [3], ...}``,
a ``scene_gt.json`` mapping ``{"<image id>": [records...]}``, or a request body
``{"poses": [records...], "reference": [9]}``.

Only the two pose keys of the converted records change (canonical labels add
``sym_index`` and ``sym_angle_deg``); every other key, and every record of
another object, is written back as it was read, in the shape it was read.

Three readers, tried in turn: a document of BOP's keys only (``cam_R_m2c``,
``cam_t_m2c``, ``obj_id``, in that order: what scene_gt.json files and most
bodies hold) is decoded into Structs (:class:`BopRecordsTable`); the usual
document into dicts by msgspec's typed decoder; any other by its untyped one.
"""

from __future__ import annotations

import json
from itertools import chain, compress
from operator import attrgetter, itemgetter
from typing import Annotated, Any

import msgspec
import numpy as np
from numpy.typing import NDArray

from ..errors import MalformedPoses, PoseError, TooLarge
from ._table import (
    OBJECT_KEY,
    ROTATION_KEY,
    SYM_ANGLE,
    SYM_INDEX,
    TRANSLATION_KEY,
    Encoded,
    Limits,
    ObjectIds,
    PoseTable,
    Update,
    symmetry_entries,
)

try:  # the service's extra, the writer: 1.3x msgspec's speed compact, 1.6x indented (28 MB here)
    import orjson
except ImportError:  # pragma: no cover - exercised without the service extra
    orjson = None  # type: ignore[assignment]

_INT64 = (-(1 << 63), (1 << 63) - 1)
#: The members of a ``{"poses": [...]}`` body.
BODY_KEYS = frozenset({"poses", "reference"})
_SHAPES = 'expected a list of pose records, a scene_gt.json mapping or {"poses": [records...]}'


def pose_arrays(records: list[Any], where: str = "poses", check_booleans: bool = True
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(N, 3, 3)`` rotations and ``(N, 3)`` translations of BOP pose records.

    One vectorised conversion; only when it fails (or may have coerced a
    boolean) are the records walked, to name the first bad one. Strings and
    booleans are not numbers here.
    """
    n = len(records)
    try:
        rotations = [rec[ROTATION_KEY] for rec in records]
        translations = [rec[TRANSLATION_KEY] for rec in records]
        rot, tra = _numbers(rotations, 9), _numbers(translations, 3)
        if rot is None or tra is None:  # rows of a matrix ([[3], [3], [3]]), or nothing to read
            rot, tra = np.asarray(rotations), np.asarray(translations)
        ok = (rot.dtype.kind in "iuf" and tra.dtype.kind in "iuf" and rot.size == 9 * n and tra.size == 3 * n
              and rot.shape in ((9 * n,), (n, 9), (n, 3, 3)) and tra.shape in ((3 * n,), (n, 3), (n, 3, 1)))
    except (TypeError, ValueError, KeyError, IndexError):
        ok = False
    if ok and check_booleans:
        # numpy turns True into 1 without a word; a boolean is never a pose entry.
        ok = not any(type(x) is bool for rec in records for key in (ROTATION_KEY, TRANSLATION_KEY)
                     for x in _flat(rec[key]))
    if not ok:
        for i, rec in enumerate(records):
            if not _record_ok(rec):
                raise PoseError(f"{where}[{i}]", f"needs {ROTATION_KEY} (9 numbers) and {TRANSLATION_KEY} "
                                                 "(3 numbers)", index=i)
        # Every record is well formed, in more than one shape (9 numbers, or 3 rows of 3).
        rot = np.asarray([_flat(rec[ROTATION_KEY]) for rec in records], dtype=np.float64)
        tra = np.asarray([_flat(rec[TRANSLATION_KEY]) for rec in records], dtype=np.float64)
    assert rot is not None and tra is not None
    return rot.astype(np.float64).reshape(n, 3, 3), tra.astype(np.float64).reshape(n, 3)


def typed_pose_arrays(records: list[Any]) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """:func:`pose_arrays` of records read by the typed decoder, whose lists hold numbers only:
    three times as fast (no numpy type inference). ``None`` where a record lacks a pose key or
    a flat pose of the right length (:func:`pose_arrays` then reads it, or names the record)."""
    n = len(records)
    try:
        rotations = list(map(itemgetter(ROTATION_KEY), records))
        translations = list(map(itemgetter(TRANSLATION_KEY), records))
        if not n or set(map(type, rotations)) != {list} or set(map(type, translations)) != {list} or \
                set(map(len, rotations)) != {9} or set(map(len, translations)) != {3}:
            return None
    except (KeyError, TypeError):
        return None
    return (np.fromiter(chain.from_iterable(rotations), np.float64, 9 * n).reshape(n, 3, 3),
            np.fromiter(chain.from_iterable(translations), np.float64, 3 * n).reshape(n, 3))


def _numbers(values: list[Any], size: int) -> NDArray[Any] | None:
    """``values``, each a flat list of ``size`` entries, as one flat array (of whatever numpy makes
    of the entries: the caller checks the kind); ``None`` unless every value has ``size`` entries.

    Flattening first lets numpy read one list of scalars, about twice as fast as a list of lists.
    """
    if not values or set(map(len, values)) != {size}:
        return None
    flat = np.asarray(list(chain.from_iterable(values)))
    return flat if flat.shape == (size * len(values),) else None


def _flat(value: Any) -> list[Any]:
    if isinstance(value, list) and value and isinstance(value[0], list):
        return [x for row in value for x in (row if isinstance(row, list) else [row])]
    return value if isinstance(value, list) else [value]


def _record_ok(rec: Any) -> bool:
    if not isinstance(rec, dict):
        return False
    for key, size in ((ROTATION_KEY, 9), (TRANSLATION_KEY, 3)):
        values = _flat(rec.get(key))
        if len(values) != size or not all(type(x) in (int, float) for x in values):
            return False
    return True


_Number = int | float
#: A record of the usual document: numbers and lists of numbers (the poses), and beside them
#: strings, booleans and null. A dict, not a ``Struct``: it keeps the record's own key order and
#: its other keys, which the writer keeps.
_Record = dict[str, list[_Number] | _Number | str | bool | None]
#: The usual documents: a list of records, a scene_gt.json mapping, a {"poses": [...]} body (its
#: "reference" among the numbers). Anything else fails validation and is read untyped.
_USUAL = msgspec.json.Decoder(list[_Record] | dict[str, list[_Record | _Number] | None])
_ANY = msgspec.json.Decoder()


def decode(data: bytes, where: str) -> tuple[Any, bool]:
    """The JSON document ``data``, and whether it is a usual pose document (see :data:`_USUAL`):
    then its records hold numbers only, read by msgspec's typed decoder in one pass."""
    try:
        return _USUAL.decode(data), True
    except msgspec.ValidationError:
        return parse_json(data, where), False  # valid JSON, or a number past the float range
    except (msgspec.DecodeError, RecursionError):
        return _standard(data, where), False


def parse_json(data: bytes, where: str) -> Any:
    """JSON with one error phrasing; NaN and Infinity are read (validation names them)."""
    try:
        return _ANY.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError, RecursionError):
        # msgspec refuses NaN, Infinity and numbers past the float range, which are not JSON
        # but which Python writes, and its errors give a byte offset: the stdlib reads those
        # numbers and says where the text is wrong, by line and column.
        return _standard(data, where)


def _standard(data: bytes, where: str) -> Any:
    """``data`` read by the standard library (see :func:`parse_json`)."""
    try:
        return json.loads(data)
    except RecursionError:
        raise MalformedPoses(where, "JSON is nested too deeply") from None
    except json.JSONDecodeError as exc:
        raise MalformedPoses(where, f"invalid JSON at line {exc.lineno} column {exc.colno}") from None
    except (ValueError, UnicodeDecodeError):
        raise MalformedPoses(where, "not valid JSON text") from None


def dumps(document: Any, pretty: bool) -> bytes:
    """``document`` as JSON; numpy rows are written as lists of numbers."""
    if orjson is not None:
        return orjson.dumps(document, option=orjson.OPT_SERIALIZE_NUMPY | (orjson.OPT_INDENT_2 if pretty else 0))
    text = json.dumps(document, indent=2 if pretty else None, default=lambda a: a.tolist())
    return text.encode()


class RecordsTable(PoseTable):
    """The records of a JSON pose document, in document order."""

    #: What a record is: a JSON parser makes plain dicts.
    record_type: type = dict

    def __init__(self, data: Any, where: str, booleans: bool, typed: bool = False) -> None:
        """``booleans``: ``data`` may hold one; ``typed``: read by the typed decoder (lists of
        numbers only, see :func:`decode`)."""
        self.data, self.where, self.booleans, self.typed = data, where, booleans, typed
        if isinstance(data, list):
            groups: dict[str, list[Any]] = {"": data}
        elif isinstance(data, dict) and "poses" in data:
            if not isinstance(data["poses"], list):
                raise PoseError(where or "poses", 'a body must be {"poses": [records...]}')
            unknown = sorted(set(data) - BODY_KEYS)
            if unknown:
                members = " and ".join(sorted(BODY_KEYS))
                raise PoseError(where or "poses", f'a {{"poses": [...]}} body holds only {members}, '
                                                  f"not {unknown[0]!r}")
            if "reference" in data and data["reference"] is None:
                raise PoseError("reference", "must be 9 numbers (a rotation, row-major), not null")
            groups, self.reference = {"": data["poses"]}, data.get("reference")
        elif isinstance(data, dict) and all(isinstance(v, list) for v in data.values()):
            groups = data  # scene_gt.json: image id -> records
        else:
            raise PoseError(where or "poses", _SHAPES)
        self.groups = groups
        #: A scene_gt.json mapping, whose rows are named by image and record.
        self.scene = not (isinstance(data, list) or "poses" in data)
        self.records = list(chain.from_iterable(groups.values()))
        self.size = len(self.records)
        if self.size and set(map(type, self.records)) != {self.record_type}:
            i = next(i for i, rec in enumerate(self.records) if not isinstance(rec, self.record_type))
            raise PoseError(self.locate(i), "every pose record must be a JSON object", index=i)

    def _object_values(self) -> list[Any]:
        """Each record's ``obj_id``, ``UNSET`` where it has none."""
        return [rec.get(OBJECT_KEY, msgspec.UNSET) for rec in self.records]

    def object_ids(self) -> ObjectIds:
        ids = self._object_values()
        if set(map(type, ids)) <= {int}:  # every record names an integer, the usual case: one conversion
            try:
                return ObjectIds(np.array(ids, dtype=np.int64), np.ones(self.size, bool), np.zeros(self.size, bool))
            except OverflowError:
                pass
        named = np.fromiter((x is not msgspec.UNSET for x in ids), dtype=bool, count=self.size)
        if not named.any():  # no record names an object (a request body, usually)
            return ObjectIds.none(self.size)
        # None where none, or no 64-bit integer
        found = [x if type(x) is int and _INT64[0] <= x <= _INT64[1] else None for x in ids]
        known = np.fromiter((0 if x is None else x for x in found), dtype=np.int64, count=self.size)
        odd = named & np.fromiter((x is None for x in found), dtype=bool, count=self.size)
        return ObjectIds(known, named, odd)

    def poses(self, rows: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        where = np.flatnonzero(rows)
        picked = self.records if len(where) == self.size else [self.records[i] for i in where.tolist()]
        arrays = typed_pose_arrays(picked) if self.typed else None
        if arrays is not None:
            return arrays
        try:
            return pose_arrays(picked, "poses", self.booleans)
        except PoseError as exc:
            if exc.index is None:
                raise
            raise PoseError(exc.where, exc.what, int(where[exc.index])) from None

    def locate(self, row: int) -> str:
        if not self.scene:
            return super().locate(row)
        image, k = self._place(row)
        return f"{self.where}: image {image}, record {k}" if self.where else f"image {image}, record {k}"

    def _place(self, row: int) -> tuple[str, int]:
        """(image, record) of a row of a scene_gt.json mapping (found when asked: a million-pose
        body needs no million tuples)."""
        for image, group in self.groups.items():
            if row < len(group):
                return image, row
            row -= len(group)
        raise IndexError(row)

    def symmetries(self, update: Update) -> dict[str, list[Any]]:
        """A ``scene_gt_sym.json``: per record, the applied symmetry, or ``None`` if not converted."""
        return self._regrouped(symmetry_entries(update, self.size))

    def _regrouped(self, rows: list[Any]) -> Any:
        """``rows`` (one per record, in document order) in the document's groups."""
        out, start = {}, 0
        for image, group in self.groups.items():
            out[image], start = rows[start:start + len(group)], start + len(group)
        return out

    def _dicts(self, records: list[Any]) -> list[dict[str, Any]]:
        """``records`` as the dicts the writer writes (a new list)."""
        return list(records)

    def _kept(self, records: list[Any]) -> list[dict[str, Any]]:
        """What a converted record keeps of each of ``records``: its keys' places and the values of
        all but its poses."""
        return records

    def converted(self, update: Update) -> Any:
        """The document with the converted records replaced (copies; the rest as read)."""
        chosen = np.flatnonzero(update.rows)
        # Python lists: orjson writes them faster than numpy rows, and the same digits.
        columns = [update.rotation.reshape(-1, 9)[chosen].tolist(), update.translation[chosen].tolist()]
        if update.sym_index is not None and update.sym_angle_deg is not None:
            columns += [update.sym_index[chosen].tolist(), update.sym_angle_deg[chosen].tolist()]
        picked = self._kept(self.records if len(chosen) == self.size else [self.records[i] for i in chosen.tolist()])
        # One comprehension (a third of a loop's time): a record keeps its keys' places, new keys last.
        if len(columns) == 2:
            new = [{**rec, ROTATION_KEY: r, TRANSLATION_KEY: t} for rec, r, t in zip(picked, *columns, strict=True)]
        else:
            new = [{**rec, ROTATION_KEY: r, TRANSLATION_KEY: t, SYM_INDEX: i, SYM_ANGLE: a}
                   for rec, r, t, i, a in zip(picked, *columns, strict=True)]
        if len(chosen) == self.size:
            records = new
        else:
            records = self._dicts(self.records)
            for i, rec in zip(chosen.tolist(), new, strict=True):
                records[i] = rec
        if isinstance(self.data, list):
            return records
        if not self.scene:
            return {**self.data, "poses": records}
        return self._regrouped(records)


def _numbers_of(size: int) -> Any:
    """A list of ``size`` numbers, its length checked by the decoder itself."""
    return Annotated[list[_Number], msgspec.Meta(min_length=size, max_length=size)]


_BopRecord = msgspec.defstruct(
    "_BopRecord", [(ROTATION_KEY, _numbers_of(9)), (TRANSLATION_KEY, _numbers_of(3)),
                   (OBJECT_KEY, int | msgspec.UnsetType, msgspec.UNSET)],
    forbid_unknown_fields=True, gc=False)  # gc=False: lists of numbers and an int hold no cycle
#: A document of BOP records; a body's "reference" among the numbers, as in :data:`_USUAL`.
_BOP = msgspec.json.Decoder(list[_BopRecord] | dict[str, list[_BopRecord | _Number] | None])  # type: ignore[valid-type]
_ROTATION_TEXT, _TRANSLATION_TEXT = f'"{ROTATION_KEY}"'.encode(), f'"{TRANSLATION_KEY}"'.encode()


class BopRecordsTable(RecordsTable):
    """A document whose records hold BOP's keys only, each in BOP's order, decoded into
    Structs: no dict per record (the decode takes 0.6 times a dict decode's time here).

    A Struct forgets its keys' order, and is written in BOP's, so :func:`bop_table` takes a
    document only where that is the order it was read in.
    """

    record_type = _BopRecord

    def _object_values(self) -> list[Any]:
        return list(map(attrgetter(OBJECT_KEY), self.records))

    def poses(self, rows: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        # The decoder checked every record: 9 and 3 numbers, no boolean.
        picked = self.records if rows.all() else list(compress(self.records, rows.tolist()))
        n = len(picked)
        return (np.fromiter(chain.from_iterable(map(attrgetter(ROTATION_KEY), picked)), np.float64, 9 * n
                            ).reshape(n, 3, 3),
                np.fromiter(chain.from_iterable(map(attrgetter(TRANSLATION_KEY), picked)), np.float64, 3 * n
                            ).reshape(n, 3))

    def _dicts(self, records: list[Any]) -> list[dict[str, Any]]:
        return msgspec.to_builtins(records)  # obj_id left out where UNSET

    def _kept(self, records: list[Any]) -> list[dict[str, Any]]:
        # The poses' places only: their values are replaced (a third of to_builtins' time).
        ids = list(map(attrgetter(OBJECT_KEY), records))
        if set(ids) == {msgspec.UNSET}:
            return [{}] * len(ids)  # one empty dict, read and never written: the poses come first
        return [{ROTATION_KEY: None, TRANSLATION_KEY: None} if i is msgspec.UNSET else
                {ROTATION_KEY: None, TRANSLATION_KEY: None, OBJECT_KEY: i} for i in ids]

    def fits(self, data: bytes) -> bool:
        """Whether each record in ``data`` has its keys in BOP's order: ``cam_R_m2c``,
        ``cam_t_m2c``, then any ``obj_id``.

        From the text: each record opens with its rotation key (a ``{``, the first record's
        whitespace, the key: once a record), and, where records name objects, each record's one
        translation key follows a list's ``]`` and a comma (the rotation's: the one list before
        it). An image named like a pose key is left to the dict path. A key given twice (JSON
        leaves duplicates to the reader) keeps its first place and its last value, as in a dict;
        a translation key twice fails the count. In valid JSON these patterns occur nowhere else:
        inside a string their quote would end it. Each count is a pass over the text (15 ms on
        28 MB).
        """
        if not self.size:
            return True
        if self.scene and (ROTATION_KEY in self.data or TRANSLATION_KEY in self.data):
            return False
        first = data.find(_ROTATION_TEXT)
        opening = data.rfind(b"{", 0, first)
        if opening < 0 or data[opening + 1:first].strip() or \
                data.count(data[opening:first + len(_ROTATION_TEXT)]) != self.size:
            return False
        if set(self._object_values()) == {msgspec.UNSET}:
            return True  # two keys: a record that opens with the rotation's has them in order
        return self._translations_second(data, first)

    def _translations_second(self, data: bytes, first: int) -> bool:
        """Whether each record's one translation key follows its rotation's list (the first
        record's rotation key is at ``first``)."""
        second = data.find(_TRANSLATION_TEXT, first)
        closing = data.rfind(b"]", first, max(second, first))
        if closing < 0 or data[closing + 1:second].strip() != b",":
            return False
        return data.count(_TRANSLATION_TEXT) == self.size and \
            data.count(data[closing:second + len(_TRANSLATION_TEXT)]) == self.size


def bop_table(data: bytes, where: str) -> BopRecordsTable | None:
    """``data`` as a :class:`BopRecordsTable`, or ``None`` where it is another document (or no
    JSON: the other readers then name what is wrong)."""
    try:
        table = BopRecordsTable(_BOP.decode(data), where, booleans=False, typed=True)
    except (msgspec.DecodeError, msgspec.ValidationError, RecursionError, PoseError):
        return None
    return table if table.fits(data) else None


def read(data: bytes, where: str, limits: Limits) -> RecordsTable:
    """A JSON pose document; more than ``limits.poses`` records is refused before the parse.

    A document of BOP records is read into Structs (:func:`bop_table`); the usual document by
    msgspec's typed decoder (see :func:`decode`); any other by its untyped one, then checked
    record by record.
    """
    if limits.poses is not None:
        count = data.count(_ROTATION_TEXT)
        if count > limits.poses:
            raise TooLarge(where or "poses", f"{count} poses exceed the limit of {limits.poses}",
                           limit=limits.poses)
    table: RecordsTable | None = bop_table(data, where)
    if table is None:
        document, usual = decode(data, where or "poses")
        # The typed decoder takes no boolean in a list of numbers: only another document may hold one.
        table = RecordsTable(document, where, not usual and (b"true" in data or b"false" in data), typed=usual)
    if limits.poses is not None and table.size > limits.poses:
        raise TooLarge(where or "poses", f"{table.size} poses exceed the limit of {limits.poses}",
                       limit=limits.poses)
    return table


def write(table: PoseTable, update: Update, pretty: bool = False) -> Encoded:
    if not isinstance(table, RecordsTable):
        raise TypeError("JSON output needs a table read from JSON")
    return dumps(table.converted(update), pretty) + (b"\n" if pretty else b"")
