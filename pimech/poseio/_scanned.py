"""JSON pose documents read and written by the compiled scanner (:mod:`pimech._jsonscan`).

A :class:`ScannedTable` answers what a :class:`~pimech.poseio.records.RecordsTable`
answers, and writes the same bytes, for the documents the scanner takes: the
usual ones, large enough to pay for it. Its rows are arrays, not a Python object
per record.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

try:  # the service's extra, as in records: the numbers' texts are orjson's
    import orjson
except ImportError:  # pragma: no cover - exercised without the service extra
    orjson = None  # type: ignore[assignment]

from .._accel import scanner
from ._table import ROTATION_KEY, ObjectIds, PoseTable, Update, symmetry_entries

#: Documents from this size on are scanned (where the scanner is loaded): below it, a few
#: records parse as fast through orjson, and the arrays would not pay for themselves.
SCAN_MIN_BYTES = 64 << 10
#: The most the scanner's arrays may take, in bytes per byte of the document: a usual document
#: needs about 1.5 (325 bytes per record of about 300), less than its records as Python objects.
MEMORY_FACTOR = 4


class ScannedTable(PoseTable):
    """The records of a JSON pose document, as arrays (see :func:`scan`)."""

    def __init__(self, module: ModuleType, data: bytes, where: str, arrays: tuple[Any, ...]) -> None:
        self._module, self._data, self.where = module, np.frombuffer(data, dtype=np.uint8), where
        meta, groups, keys, bits, tok_s, tok_e, tok_int, obj = arrays
        records, nkeys, ngroups = int(meta[2]), int(meta[3]), int(meta[4])
        self._meta, self._groups, self._keys = meta, groups[:ngroups], keys[:nkeys]
        self._tok_s, self._tok_e, self._tok_int, self._obj = tok_s[:records], tok_e[:records], \
            tok_int[:records], obj[:records]
        self._numbers = bits[:records].view(np.float64)
        self.size = records
        self.scene = int(meta[1]) == module.SCENE
        self._image_ids: list[str] | None = None

    def object_ids(self) -> ObjectIds:
        named = self._obj[:, 1].astype(bool)
        return ObjectIds(self._obj[:, 0].copy(), named, np.zeros(self.size, dtype=bool))

    def poses(self, rows: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        picked = self._numbers[rows]
        return np.ascontiguousarray(picked[:, :9]).reshape(-1, 3, 3), np.ascontiguousarray(picked[:, 9:])

    def _images(self) -> list[str]:
        """The image ids of a scene (the one group of a list or a body has no id)."""
        if self._image_ids is None:
            data = self._data.tobytes() if self.scene else b""
            self._image_ids = [data[s + 1:e - 1].decode("ascii") if self.scene else ""
                               for s, e, _ in self._groups.tolist()]
        return self._image_ids

    def _bounds(self) -> list[int]:
        return [*self._groups[:, 2].tolist(), self.size]

    def locate(self, row: int) -> str:
        if not self.scene:
            return super().locate(row)
        bounds = self._bounds()
        g = int(np.searchsorted(bounds, row, side="right")) - 1
        while bounds[g + 1] <= row:  # images with no record share a bound
            g += 1
        image, k = self._images()[g], row - bounds[g]
        return f"{self.where}: image {image}, record {k}" if self.where else f"image {image}, record {k}"

    def symmetries(self, update: Update) -> dict[str, list[Any]]:
        """A ``scene_gt_sym.json`` (see :meth:`RecordsTable.symmetries`)."""
        entries, bounds = symmetry_entries(update, self.size), self._bounds()
        return {image: entries[bounds[g]:bounds[g + 1]] for g, image in enumerate(self._images())}

    def encoded(self, update: Update, pretty: bool, end: bytes = b"") -> bytes:
        """The document with the converted records replaced, then ``end``: the bytes
        :meth:`RecordsTable.converted` gives through orjson."""
        numbers = self._numbers.copy()
        rows = update.rows
        numbers[rows, :9] = update.rotation.reshape(-1, 9)[rows]
        numbers[rows, 9:] = update.translation.reshape(-1, 3)[rows]
        text, spans = self._texts(numbers.reshape(-1))
        # A record left as it was writes a whole number as the input did (an int to orjson).
        original = self._tok_int.astype(bool) & ~rows[:, None]
        with_sym = update.sym_index is not None and update.sym_angle_deg is not None
        sym_text, sym_spans = np.zeros(0, dtype=np.uint8), np.zeros((0, 2), dtype=np.int64)
        if update.sym_index is not None and update.sym_angle_deg is not None:
            index_text, index_spans = self._texts(update.sym_index)
            angle_text, angle_spans = self._texts(update.sym_angle_deg)
            sym_text = np.concatenate([index_text, angle_text])
            sym_spans = np.empty((2 * self.size, 2), dtype=np.int64)
            sym_spans[0::2], sym_spans[1::2] = index_spans, angle_spans + len(index_text)
        # Every byte written is an input byte, a number's text or layout: at most 30 bytes
        # (comma, new line, indent, colon, brackets) around each group, record, key and number.
        bound = len(self._data) + len(text) + len(sym_text) + len(end) + 64 + 30 * (
            len(self._groups) + len(self._keys) + (3 + self._module.NUMBERS) * self.size)
        # Not a zero-filled buffer of the bound (a bytearray's): only the pages written are
        # ever resident, so the answer costs its own size twice at most, not the bound.
        out = np.empty(bound, dtype=np.uint8)
        size = self._module.emit(out, pretty, self._data, self._meta, self._groups, self._keys, self._obj,
                                 spans, original, self._tok_s, self._tok_e, text, with_sym, rows, sym_text,
                                 sym_spans)
        out[size:size + len(end)] = np.frombuffer(end, dtype=np.uint8)
        return out[:size + len(end)].tobytes()

    def _texts(self, values: NDArray[Any]) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
        """orjson's text of ``values`` (its numpy path writes the digits of its float path, four
        times as fast) and the span of each number in it."""
        text = np.frombuffer(orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY), dtype=np.uint8)
        spans = np.empty((values.size, 2), dtype=np.int64)
        self._module.split_numbers(text, spans)
        return text, spans


def scan(data: bytes, where: str, rotation_keys: int | None = None) -> ScannedTable | None:
    """``data`` read by the scanner, or ``None``: the scanner is not loaded, the document is small
    or not of the usual shape, or two images share an id (the general path reads it then).
    ``rotation_keys``: how many ``"cam_R_m2c"`` it holds, where the caller counted them already
    (a count reads the whole document: 11 ms for 28 MB here)."""
    module = scanner() if orjson is not None and len(data) >= SCAN_MIN_BYTES else None
    if module is None:
        return None
    # Upper bounds of what the scanner fills: every record names cam_R_m2c and has at most
    # MAX_KEYS keys, each after a colon; every group but a list's one follows a colon. A document
    # that would need more than MEMORY_FACTOR times its size (rotation keys or colons by the
    # million, say) is left to the general path and its own limits. (Each count reads the whole
    # document: two of them at most.)
    records = data.count(f'"{ROTATION_KEY}"'.encode()) if rotation_keys is None else rotation_keys
    colons = data.count(b":")
    keys = min(colons, module.MAX_KEYS * records)
    groups_bound = colons + 1
    if records * (25 * module.NUMBERS + 24) + 40 * keys + 24 * groups_bound > MEMORY_FACTOR * len(data):
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    meta = np.zeros(5, dtype=np.int64)
    groups = np.zeros((groups_bound, 3), dtype=np.int64)
    arrays = (meta, groups, np.zeros((keys, 5), dtype=np.int64), np.zeros((records, module.NUMBERS), np.uint64),
              np.zeros((records, module.NUMBERS), np.int64), np.zeros((records, module.NUMBERS), np.int64),
              np.zeros((records, module.NUMBERS), np.uint8), np.zeros((records, 3), np.int64))
    if module.scan(buf, *arrays) != 0:
        return None
    table = ScannedTable(module, data, where, arrays)
    images = table._images()
    if table.scene and len(set(images)) != len(images):
        return None  # the general path keeps the last of two same keys, at the first one's place
    return table


def warm_up() -> None:
    """Compile (once per install) or load the scanner's code now, for every path a request takes:
    a process that calls this answers its first large document at full speed."""
    record = b'{"cam_R_m2c": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "cam_t_m2c": [0.5, 1, 2], "obj_id": 1}'
    count = SCAN_MIN_BYTES // len(record) + 1
    documents = (b'{"0": [' + b", ".join([record] * count) + b"]}", b"[" + b",".join([record] * count) + b"]")
    for data in documents:
        table = scan(data, "")
        if table is None:
            return  # no scanner here (no numba, or not loaded)
        rows = np.ones(table.size, dtype=bool)
        update = Update.nothing(table.size, symmetry=True)
        update.rows = rows
        for pretty in (True, False):
            table.encoded(update, pretty)
            table.encoded(update.poses_only(), pretty)
