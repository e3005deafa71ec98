"""What an Arrow IPC stream decodes to, read from its metadata before decoding.

A compressed stream says nothing of its decoded size up front: a 31 KB zstd
body can hold a 1 GB column, and ``pyarrow`` decompresses a batch whole as it
reads it. Every record batch (and dictionary batch) message lists its buffers
in its flatbuffer metadata; a compressed buffer starts with its decoded length
(int64). Summing those bounds what reading the stream will allocate, so a
stream can be refused before a byte is decompressed.

An IPC *file* is read through its footer, whose blocks say where each batch
lies (and may name one batch many times): :func:`file_blocks` lists them, so
that each batch a reader will decode is counted, as the stream's are.

Only the few flatbuffer fields needed are read (Arrow's ``Message.fbs`` and
``File.fbs``): ``Message.header_type``/``header``, ``RecordBatch.buffers``/
``compression``, ``DictionaryBatch.data``, ``Footer.dictionaries``/``recordBatches``.
"""

from __future__ import annotations

import struct
from typing import Any

_RECORD_BATCH, _DICTIONARY_BATCH = 3, 2
_FILE_MAGIC = b"ARROW1"


class MalformedIPC(ValueError):
    """Metadata that does not describe its body."""


class _Table:
    """A flatbuffer table: its fields by index (absent fields are ``None``)."""

    def __init__(self, buf: bytes, pos: int) -> None:
        if pos < 0 or pos + 4 > len(buf):
            raise MalformedIPC("a table lies outside the metadata")
        self.buf, self.pos = buf, pos
        vtable = pos - struct.unpack_from("<i", buf, pos)[0]
        if vtable < 0 or vtable + 4 > len(buf):
            raise MalformedIPC("a vtable lies outside the metadata")
        size = struct.unpack_from("<H", buf, vtable)[0]
        if vtable + size > len(buf) or size < 4:
            raise MalformedIPC("a vtable lies outside the metadata")
        self.offsets = struct.unpack_from(f"<{(size - 4) // 2}H", buf, vtable + 4)

    def _field(self, index: int) -> int | None:
        off = self.offsets[index] if index < len(self.offsets) else 0
        return None if off == 0 else self.pos + off

    def scalar(self, index: int, fmt: str, default: int = 0) -> int:
        at = self._field(index)
        if at is None:
            return default
        if at + struct.calcsize(fmt) > len(self.buf):
            raise MalformedIPC("a field lies outside the metadata")
        return int(struct.unpack_from(fmt, self.buf, at)[0])

    def _target(self, index: int) -> int | None:
        at = self._field(index)
        if at is None:
            return None
        if at + 4 > len(self.buf):
            raise MalformedIPC("a field lies outside the metadata")
        return at + struct.unpack_from("<I", self.buf, at)[0]

    def table(self, index: int) -> _Table | None:
        at = self._target(index)
        return None if at is None else _Table(self.buf, at)

    def structs(self, index: int, fmt: str) -> list[tuple[int, ...]]:
        at = self._target(index)
        if at is None:
            return []
        if at + 4 > len(self.buf):
            raise MalformedIPC("a vector lies outside the metadata")
        count = struct.unpack_from("<I", self.buf, at)[0]
        size = struct.calcsize(fmt)
        if at + 4 + count * size > len(self.buf):
            raise MalformedIPC("a vector lies outside the metadata")
        return [struct.unpack_from(fmt, self.buf, at + 4 + k * size) for k in range(count)]


def _batch_size(batch: _Table, body: memoryview) -> int:
    """The bytes a RecordBatch's buffers decode to."""
    compressed = batch.table(3) is not None
    total = 0
    for offset, length in batch.structs(2, "<qq"):
        if offset < 0 or length < 0 or offset + length > len(body):
            raise MalformedIPC("a buffer lies outside the message body")
        if not compressed or length == 0:
            total += length
            continue
        if length < 8:
            raise MalformedIPC("a compressed buffer is shorter than its length prefix")
        decoded = struct.unpack_from("<q", body, offset)[0]
        total += length - 8 if decoded == -1 else max(decoded, 0)
    return total


def _batch_of(message: Any) -> _Table | None:
    meta = message.metadata.to_pybytes()
    if len(meta) < 4:
        raise MalformedIPC("message metadata is too short")
    root = _Table(meta, struct.unpack_from("<I", meta, 0)[0])
    kind = root.scalar(1, "<B")
    header = root.table(2)
    if header is None or kind not in (_RECORD_BATCH, _DICTIONARY_BATCH):
        return None
    return header if kind == _RECORD_BATCH else header.table(1)


def batch_rows(message: Any) -> int:
    """The rows of a record batch message (0 for any other message)."""
    if message.type != "record batch":
        return 0
    batch = _batch_of(message)
    return 0 if batch is None else batch.scalar(0, "<q")


def decoded_size(message: Any) -> int:
    """The bytes one ``pyarrow.ipc.Message`` decodes to (0 for a schema)."""
    batch = _batch_of(message)
    if batch is None:
        return 0
    body = memoryview(b"") if message.body is None else memoryview(message.body)  # no copy
    return _batch_size(batch, body)


def file_blocks(data: bytes) -> list[tuple[int, int]]:
    """``(offset, length)`` of every dictionary and record batch message an IPC file's footer lists,
    each checked to lie inside the file."""
    end = len(data) - len(_FILE_MAGIC) - 4
    if len(data) < 2 * len(_FILE_MAGIC) + 4 or not data.startswith(_FILE_MAGIC) or not data.endswith(_FILE_MAGIC):
        raise MalformedIPC("not an Arrow IPC file (no ARROW1 magic)")
    size = struct.unpack_from("<i", data, end)[0]
    if size < 4 or size > end - len(_FILE_MAGIC):
        raise MalformedIPC("the footer lies outside the file")
    footer = data[end - size: end]
    root = _Table(footer, struct.unpack_from("<I", footer, 0)[0])
    blocks = []
    for offset, meta, body in root.structs(2, "<qi4xq") + root.structs(3, "<qi4xq"):
        if offset < 0 or meta < 0 or body < 0 or offset + meta + body > end - size:
            raise MalformedIPC("a batch lies outside the file")
        blocks.append((offset, meta + body))
    return blocks
