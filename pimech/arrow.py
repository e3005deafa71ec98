"""Pose tables as Apache Arrow (IPC streams, Arrow files, Parquet); needs ``pyarrow``.

A pose table has a ``cam_R_m2c`` column (fixed-size list of 9 float64,
row-major; a variable-size list of 9 is accepted too) and a ``cam_t_m2c``
column (3 float64); every other column is kept as it is. ``canonicalize``
adds ``sym_index`` (int64) and ``sym_angle_deg`` (float64).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import OptionError, PoseError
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


def read_stream(data: bytes, limit: int | None = None, where: str = "poses") -> Any:
    """A table from Arrow IPC stream bytes, refusing more than ``limit`` rows
    as soon as the batches read so far exceed it."""
    pa = _pa()
    try:
        reader = pa.ipc.open_stream(io.BytesIO(data))
        batches, rows = [], 0
        for batch in reader:
            rows += batch.num_rows
            if limit is not None and rows > limit:
                raise PoseError(where, f"more than {limit} poses", index=None)
            batches.append(batch)
        return pa.Table.from_batches(batches, schema=reader.schema)
    except PoseError:
        raise
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise PoseError(where, f"not an Arrow IPC stream ({str(exc)[:80]})") from None


def write_stream(table: Any) -> bytes:
    pa = _pa()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return bytes(sink.getvalue())


def read_table(path: str | Path) -> Any:
    """A pose table from a ``.parquet`` or ``.arrow``/``.feather`` (IPC file) file."""
    pa = _pa()
    path = Path(path)
    try:
        if path.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            return pq.read_table(path)
        with pa.memory_map(str(path)) as source:
            try:
                return pa.ipc.open_file(source).read_all()
            except pa.ArrowInvalid:
                source.seek(0)
                return pa.ipc.open_stream(source).read_all()
    except (pa.ArrowException, OSError) as exc:
        raise PoseError(str(path), f"cannot read the pose table ({str(exc)[:80]})") from None


def write_table(table: Any, path: str | Path) -> None:
    """Write atomically as Parquet or as an Arrow IPC file, by suffix."""
    pa = _pa()
    from .files import write_atomic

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
