"""Pose tables as Apache Arrow (IPC streams, Arrow files, Parquet); needs ``pyarrow``.

A pose table has a ``cam_R_m2c`` column (fixed-size list of 9 float64,
row-major; a variable-size list of 9 is accepted too) and a ``cam_t_m2c``
column (3 float64); every other column is kept as it is. ``canonicalize``
adds ``sym_index`` (int64) and ``sym_angle_deg`` (float64).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._ipc import batch_rows, decoded_size
from .errors import OptionError, PimechError, PoseError, TooLarge
from .files import require_regular, write_atomic
from .posefile import ROTATION_KEY, TRANSLATION_KEY

#: File suffixes read and written as pose tables.
TABLE_SUFFIXES = (".parquet", ".arrow", ".feather")


def _pa() -> Any:
    try:
        import pyarrow
    except ImportError:
        raise OptionError("arrow", "Arrow and Parquet need the pyarrow package (pip install 'pimech[arrow]')") \
            from None
    return pyarrow


def _column(table: Any, name: str, width: int, where: str) -> NDArray[np.float64]:
    pa = _pa()
    if name not in table.column_names:
        raise PoseError(where, f"pose table has no {name} column (columns: {', '.join(table.column_names)})")
    col = table.column(name).combine_chunks()
    if col.null_count:
        first = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
        raise PoseError(f"{where}[{first}]", f"{name} is null", index=first)
    kind = col.type
    if not (pa.types.is_fixed_size_list(kind) or pa.types.is_list(kind) or pa.types.is_large_list(kind)):
        raise PoseError(where, f"{name} must be a list of {width} numbers per row, not {kind}")
    if not (pa.types.is_floating(kind.value_type) or pa.types.is_integer(kind.value_type)):
        raise PoseError(where, f"{name} must hold numbers, not {kind.value_type}")
    if pa.types.is_fixed_size_list(kind):
        if kind.list_size != width:
            raise PoseError(where, f"{name} must have {width} values per row, not {kind.list_size}")
    else:
        lengths = col.value_lengths().to_numpy(zero_copy_only=False)
        bad = np.flatnonzero(lengths != width)
        if bad.size:
            raise PoseError(f"{where}[{int(bad[0])}]", f"{name} must have {width} values", index=int(bad[0]))
    values = col.flatten()
    if values.null_count:
        raise PoseError(where, f"{name} holds null values")
    return values.to_numpy(zero_copy_only=False).astype(np.float64).reshape(len(col), width)


def rows_of(table: Any, obj_id: int | None, where: str = "poses") -> NDArray[np.bool_]:
    """Which rows are object ``obj_id``'s (all without an ``obj_id`` column or an object)."""
    pa = _pa()
    if obj_id is None or "obj_id" not in table.column_names:
        return np.ones(table.num_rows, dtype=bool)
    column = table.column("obj_id")
    if not pa.types.is_integer(column.type):
        raise PoseError(where, f"the obj_id column must hold integers, not {column.type}")
    return np.asarray(column.fill_null(-1).to_numpy(zero_copy_only=False) == obj_id)


def poses_of(table: Any, where: str = "poses") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(N, 3, 3)`` rotations and ``(N, 3)`` translations of a pose table."""
    rot = _column(table, ROTATION_KEY, 9, where)
    return rot.reshape(-1, 3, 3), _column(table, TRANSLATION_KEY, 3, where)


def with_poses(table: Any, rotation: NDArray[np.float64], translation: NDArray[np.float64],
               sym_index: NDArray[np.int64] | None = None, sym_angle_deg: NDArray[np.float64] | None = None) -> Any:
    """The table with its pose columns replaced (and symmetry columns set), others kept."""
    pa = _pa()
    n = len(rotation)
    rot = pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(rotation, np.float64).reshape(-1)), 9)
    tra = pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(translation, np.float64).reshape(-1)), 3)
    out = table.set_column(table.column_names.index(ROTATION_KEY), ROTATION_KEY, rot)
    out = out.set_column(out.column_names.index(TRANSLATION_KEY), TRANSLATION_KEY, tra)
    for name, values in (("sym_index", sym_index), ("sym_angle_deg", sym_angle_deg)):
        if values is None:
            continue
        arr = pa.array(np.asarray(values).reshape(n))
        out = (out.set_column(out.column_names.index(name), name, arr) if name in out.column_names
               else out.append_column(name, arr))
    return out


def _check_decoded(pa: Any, data: bytes, limit: int | None, max_bytes: int | None, where: str) -> None:
    """Refuse, from the messages' metadata alone, a stream that decodes past ``max_bytes``
    or holds more than ``limit`` rows: nothing is decompressed yet."""
    decoded, rows = 0, 0
    for message in pa.ipc.MessageReader.open_stream(pa.py_buffer(data)):
        decoded += decoded_size(message)
        if max_bytes is not None and decoded > max_bytes:
            raise TooLarge(where, f"the Arrow stream decodes to more than {max_bytes} bytes", limit=max_bytes)
        rows += batch_rows(message)
        if limit is not None and rows > limit:
            raise TooLarge(where, f"more than {limit} poses", limit=limit)


def _checked_names(schema: Any, where: str) -> None:
    try:
        names = list(schema.names)
    except UnicodeDecodeError:
        raise PoseError(where, "a column name is not UTF-8") from None
    for name in (ROTATION_KEY, TRANSLATION_KEY, "sym_index", "sym_angle_deg"):
        if names.count(name) > 1:
            raise PoseError(where, f"the column {name} appears {names.count(name)} times")


def read_stream(data: bytes, limit: int | None = None, where: str = "poses", max_bytes: int | None = None) -> Any:
    """A validated table from Arrow IPC stream bytes.

    More than ``limit`` rows, or more than ``max_bytes`` once decoded
    (compression included), is a :class:`~pimech.errors.TooLarge` found from
    the stream's metadata before anything is decoded. Every batch is then
    validated in full (offsets within their values, UTF-8 strings), so a
    malformed stream is a :class:`~pimech.errors.PoseError`, never a crash
    later on.
    """
    pa = _pa()
    try:
        _check_decoded(pa, data, limit, max_bytes, where)
        reader = pa.ipc.open_stream(pa.py_buffer(data))
        _checked_names(reader.schema, where)
        batches = []
        for batch in reader:
            batch.validate(full=True)
            batches.append(batch)
        return pa.Table.from_batches(batches, schema=reader.schema)
    except PimechError:
        raise
    except (pa.ArrowException, OSError, ValueError, IndexError, UnicodeDecodeError) as exc:
        raise PoseError(where, f"not a valid Arrow IPC stream ({str(exc)[:80]})") from None


def write_stream(table: Any) -> bytes:
    pa = _pa()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return bytes(sink.getvalue())


def read_table(path: str | Path) -> Any:
    """A validated pose table from a ``.parquet`` or ``.arrow``/``.feather`` (IPC file or stream) file."""
    pa = _pa()
    path = Path(path)
    require_regular(path, error=PoseError)
    try:
        if path.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            _checked_names(pq.read_schema(path), str(path))  # before a read that would trip on them
            table = pq.read_table(path)
        else:
            with pa.memory_map(str(path)) as source:
                try:
                    table = pa.ipc.open_file(source).read_all()
                except pa.ArrowInvalid:
                    source.seek(0)
                    table = pa.ipc.open_stream(source).read_all()
            _checked_names(table.schema, str(path))
        table.validate(full=True)
        return table
    except PimechError:
        raise
    except (pa.ArrowException, OSError, ValueError, IndexError, UnicodeDecodeError) as exc:
        raise PoseError(str(path), f"cannot read the pose table ({str(exc)[:80]})") from None


def write_table(table: Any, path: str | Path) -> None:
    """Write atomically as Parquet or as an Arrow IPC file, by suffix."""
    pa = _pa()
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        buf = pa.BufferOutputStream()
        pq.write_table(table, buf)
        write_atomic(path, bytes(buf.getvalue()))
        return
    sink = pa.BufferOutputStream()
    with pa.ipc.new_file(sink, table.schema) as writer:
        writer.write_table(table)
    write_atomic(path, bytes(sink.getvalue()))
