"""Pose tables as Apache Arrow (IPC streams, Arrow files, Parquet); needs ``pyarrow``.

A pose table has a ``cam_R_m2c`` column (fixed-size list of 9 float64,
row-major; a variable-size list of 9 is accepted too) and a ``cam_t_m2c``
column (3 float64); every other column is kept as it is, an integer
``obj_id`` column names each row's object. ``canonicalize`` adds
``sym_index`` (int64, ``-1`` on rows not converted) and ``sym_angle_deg``
(float64, NaN there).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import MalformedPoses, OptionError, PimechError, PoseError, TooLarge
from ._ipc import MalformedIPC, batch_rows, decoded_size, file_blocks
from ._table import (
    ROTATION_KEY,
    SYM_ANGLE,
    SYM_INDEX,
    TRANSLATION_KEY,
    Encoded,
    Limits,
    ObjectIds,
    PoseTable,
    Update,
)


def _pa() -> Any:
    try:
        import pyarrow
    except ImportError:
        raise OptionError("arrow", "Arrow and Parquet need the pyarrow package (pip install 'pimech[arrow]')") \
            from None
    return pyarrow


def numbers(table: Any, name: str, width: int, where: str) -> NDArray[np.float64]:
    """(N, width): a column of ``width`` numbers per row, checked (no nulls, every row its width)."""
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
    # A float64 column is read where Arrow holds it (read-only): no copy per pose.
    return values.to_numpy(zero_copy_only=False).astype(np.float64, copy=False).reshape(len(col), width)


def poses_of(table: Any, where: str = "poses") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(N, 3, 3)`` rotations and ``(N, 3)`` translations of a pose table."""
    rot = numbers(table, ROTATION_KEY, 9, where)
    return rot.reshape(-1, 3, 3), numbers(table, TRANSLATION_KEY, 3, where)


def with_poses(table: Any, rotation: NDArray[np.float64], translation: NDArray[np.float64],
               sym_index: NDArray[np.int64] | None = None, sym_angle_deg: NDArray[np.float64] | None = None) -> Any:
    """The table with its pose columns replaced (and symmetry columns set), others kept."""
    pa = _pa()
    n = len(rotation)
    rot = pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(rotation, np.float64).reshape(-1)), 9)
    tra = pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(translation, np.float64).reshape(-1)), 3)
    out = table.set_column(table.column_names.index(ROTATION_KEY), ROTATION_KEY, rot)
    out = out.set_column(out.column_names.index(TRANSLATION_KEY), TRANSLATION_KEY, tra)
    return with_columns(out, {name: np.asarray(values).reshape(n) for name, values
                              in ((SYM_INDEX, sym_index), (SYM_ANGLE, sym_angle_deg)) if values is not None})


def with_columns(table: Any, columns: dict[str, NDArray[Any]]) -> Any:
    """The table with one column per entry of ``columns`` (N,), replaced where it has one."""
    pa = _pa()
    out = table
    for name, values in columns.items():
        arr = pa.array(values)
        out = (out.set_column(out.column_names.index(name), name, arr) if name in out.column_names
               else out.append_column(name, arr))
    return out


def stream_of(table: Any) -> Encoded:
    """A ``pyarrow.Table`` as an Arrow IPC stream, written once into its own buffer."""
    return _written(table, _pa().ipc.new_stream)


def _check_decoded(messages: Any, limit: int | None, max_bytes: int | None, where: str, what: str) -> None:
    """Refuse, from the messages' metadata alone, a stream or file (``what``) that decodes past
    ``max_bytes`` or holds more than ``limit`` rows: nothing is decompressed yet."""
    decoded, rows = 0, 0
    for message in messages:
        decoded += decoded_size(message)
        if max_bytes is not None and decoded > max_bytes:
            raise TooLarge(where, f"the Arrow {what} decodes to more than {max_bytes} bytes", limit=max_bytes)
        rows += batch_rows(message)
        if limit is not None and rows > limit:
            raise TooLarge(where, f"more than {limit} poses", limit=limit)


def _file_messages(pa: Any, data: bytes) -> Any:
    """The messages an IPC file's footer names, in its order (one batch named twice, twice)."""
    buffer = pa.py_buffer(data)
    try:
        blocks = file_blocks(data)
    except MalformedIPC as exc:
        raise pa.ArrowInvalid(str(exc)) from None
    for offset, length in blocks:
        yield pa.ipc.read_message(buffer.slice(offset, length))


def _checked_names(schema: Any, where: str) -> None:
    try:
        names = list(schema.names)
    except UnicodeDecodeError:
        raise MalformedPoses(where, "a column name is not UTF-8") from None
    for name in (ROTATION_KEY, TRANSLATION_KEY, SYM_INDEX, SYM_ANGLE):
        if names.count(name) > 1:
            raise MalformedPoses(where, f"the column {name} appears {names.count(name)} times")


class ArrowTable(PoseTable):
    """A ``pyarrow.Table`` of poses; its other columns are written back as read."""

    def __init__(self, table: Any, where: str) -> None:
        self.table, self.where, self.size = table, where, table.num_rows
        self._poses: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def object_ids(self) -> ObjectIds:
        pa = _pa()
        if "obj_id" not in self.table.column_names:
            return ObjectIds.none(self.size)
        column = self.table.column("obj_id")
        if not pa.types.is_integer(column.type):
            raise PoseError(self.where or "poses", f"the obj_id column must hold integers, not {column.type}")
        named = ~np.asarray(column.is_null().to_numpy(zero_copy_only=False), dtype=bool)
        values = np.asarray(column.fill_null(0).to_numpy(zero_copy_only=False))
        odd = named & (values > np.iinfo(np.int64).max) if values.dtype == np.uint64 else np.zeros(self.size, bool)
        return ObjectIds(np.where(odd, 0, values).astype(np.int64), named, odd)

    def all_poses(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every row's pose (the columns are checked whole, so an error names a table row)."""
        if self._poses is None:
            self._poses = poses_of(self.table, "poses")
        return self._poses

    def poses(self, rows: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        rot, tra = self.all_poses()
        return (rot, tra) if rows.all() else (rot[rows], tra[rows])

    def converted(self, update: Update) -> Any:
        """The table with the converted rows' poses replaced (and the symmetry columns set)."""
        rotation, translation = update.rotation, update.translation
        if not update.rows.all():  # rows of other objects keep their poses
            rot, tra = self.all_poses()
            keep = ~update.rows
            rotation, translation = rotation.copy(), translation.copy()
            rotation[keep], translation[keep] = rot[keep], tra[keep]
        return with_poses(self.table, rotation, translation, update.sym_index, update.sym_angle_deg)


def _table_of(table: PoseTable) -> Any:
    if not isinstance(table, ArrowTable):
        raise TypeError("Arrow and Parquet output needs a table read from Arrow or Parquet")
    return table


def _guarded(where: str, read: Any) -> Any:
    pa = _pa()
    try:
        return read(pa)
    except PimechError:
        raise
    except (pa.ArrowException, OSError, EOFError, ValueError, IndexError, UnicodeDecodeError) as exc:
        raise MalformedPoses(where or "poses", f"not a valid pose table ({str(exc)[:80]})") from None


def _validated(table: Any, where: str, limits: Limits) -> ArrowTable:
    _checked_names(table.schema, where or "poses")
    table.validate(full=True)
    if limits.poses is not None and table.num_rows > limits.poses:
        raise TooLarge(where or "poses", f"{table.num_rows} poses exceed the limit of {limits.poses}",
                       limit=limits.poses)
    return ArrowTable(table, where)


def read_stream(data: bytes, where: str, limits: Limits) -> ArrowTable:
    """An Arrow IPC stream, validated in full.

    More than ``limits.poses`` rows, or more than ``limits.decoded_bytes``
    once decoded (compression included), is a :class:`~pimech.errors.TooLarge`
    found from the stream's metadata before anything is decoded. Every batch
    is then validated in full (offsets within their values, UTF-8 strings), so
    a malformed stream is refused here, never a crash later on.
    """
    def read(pa: Any) -> Any:
        _check_decoded(pa.ipc.MessageReader.open_stream(pa.py_buffer(data)), limits.poses, limits.decoded_bytes,
                       where or "poses", "stream")
        reader = pa.ipc.open_stream(pa.py_buffer(data), options=_inline(pa))
        _checked_names(reader.schema, where or "poses")
        batches = []
        for batch in reader:
            batch.validate(full=True)
            batches.append(batch)
        return pa.Table.from_batches(batches, schema=reader.schema)

    return _guarded(where, lambda pa: _validated(read(pa), where, limits))


def read_file(data: bytes, where: str, limits: Limits) -> ArrowTable:
    """An Arrow IPC file (or a stream in a file), bounded as :func:`read_stream` is: each batch its
    footer names is counted, rows and decoded bytes, before any is decompressed."""
    def read(pa: Any) -> Any:
        if not data.startswith(b"ARROW1"):
            return read_stream(data, where, limits).table
        _check_decoded(_file_messages(pa, data), limits.poses, limits.decoded_bytes, where or "poses", "file")
        return pa.ipc.open_file(pa.py_buffer(data), options=_inline(pa)).read_all()

    return _guarded(where, lambda pa: _validated(read(pa), where, limits))


def _inline(pa: Any) -> Any:
    """IPC reading that decompresses in the calling thread: Arrow's threads would hold the body's
    buffers (Python bytes, read without a copy), see :func:`_owned`."""
    return pa.ipc.IpcReadOptions(use_threads=False)


def _owned(pa: Any, data: bytes) -> Any:
    """``data`` copied into a buffer Arrow owns. Parquet decodes columns on Arrow's threads, and a
    thread that drops the last reference to a buffer over Python bytes takes the GIL to do it:
    one that does so while the interpreter exits aborts the process ("terminate called without
    an active exception", seen after a CLI error on a Parquet file). One copy of the file."""
    buf = pa.allocate_buffer(len(data))
    np.frombuffer(buf, dtype=np.uint8)[:] = np.frombuffer(data, dtype=np.uint8)
    return buf


def read_parquet(data: bytes, where: str, limits: Limits) -> ArrowTable:
    """Parquet, its schema and its row and decoded-size counts checked from the footer first."""
    def read(pa: Any) -> Any:
        import pyarrow.parquet as pq

        source = pq.ParquetFile(pa.BufferReader(_owned(pa, data)))
        _checked_names(source.schema_arrow, where or "poses")  # before a read that would trip on them
        meta = source.metadata
        decoded = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        if limits.decoded_bytes is not None and decoded > limits.decoded_bytes:
            raise TooLarge(where or "poses", f"the Parquet file decodes to more than {limits.decoded_bytes} "
                                             "bytes", limit=limits.decoded_bytes)
        if limits.poses is not None and meta.num_rows > limits.poses:
            raise TooLarge(where or "poses", f"{meta.num_rows} poses exceed the limit of {limits.poses}",
                           limit=limits.poses)
        return source.read()

    return _guarded(where, lambda pa: _validated(read(pa), where, limits))


def _ipc(table: PoseTable, update: Update, writer: Any) -> Encoded:
    """The converted table through an IPC ``writer`` (``new_stream`` or ``new_file``)."""
    return _written(_table_of(table).converted(update), writer)


def _written(out: Any, writer: Any) -> Encoded:
    pa = _pa()
    # Sized first (a mock stream copies nothing), then written once into its own buffer: a growing
    # stream would copy the whole answer each time it doubles.
    size = pa.MockOutputStream()
    with writer(size, out.schema) as w:
        w.write_table(out)
    data = bytearray(size.size())
    with writer(pa.FixedSizeBufferWriter(pa.py_buffer(data)), out.schema) as w:
        w.write_table(out)
    return data


def write_stream(table: PoseTable, update: Update, pretty: bool = False) -> Encoded:
    return _ipc(table, update, _pa().ipc.new_stream)


def write_file(table: PoseTable, update: Update, pretty: bool = False) -> Encoded:
    return _ipc(table, update, _pa().ipc.new_file)


def write_parquet(table: PoseTable, update: Update, pretty: bool = False) -> bytes:
    pa = _pa()
    import pyarrow.parquet as pq

    buf = pa.BufferOutputStream()
    pq.write_table(_table_of(table).converted(update), buf)
    return bytes(buf.getvalue())
