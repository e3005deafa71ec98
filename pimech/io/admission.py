"""Admission before allocation: what a file's header declares, checked against the bytes it holds.

Every format has an entry in :data:`ADMISSIONS`, and :func:`pimech.io.load_bytes`
calls it before the format's reader runs, so no reader (nor the parser it calls)
allocates for counts that the file cannot back. A count declared in a header
(PLY elements, OFF vertices and faces, STL triangles, PCD points, an NPY shape)
is admitted when the bytes after the header can hold that many elements at
their smallest encoding: in binary, the element's fixed size; in text, two
bytes a number (a digit and a separator). What is then allocated is in
proportion to the bytes present (``docs/conventions.md`` §8: the memory model).

Formats whose counts are not declared up front (OBJ, XYZ: a line an element)
are read in proportion to their text. glTF declares its counts per accessor,
so :mod:`.gltf` admits each accessor against its buffer view when it reads it,
and bounds what a file *materialises* (accessors without data, primitives that
share an accessor, instances) by :data:`AMPLIFICATION` per byte it holds.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable

from ..errors import GeometryError
from ..geometry import MAX_FACES, MAX_VERTICES

#: A glTF file materialises at most this many elements (vertices, indices, colours, texture coordinates,
#: each primitive's triangles, each instance's vertices and faces) per :data:`BYTES_PER_ELEMENT` bytes it
#: holds, or :data:`FREE_ELEMENTS`, whichever is more: a mesh stores a vertex in 12 bytes or more and
#: builds a few elements of each, a part instanced a dozen times is within it; a 664-byte file that
#: declares 2e8 vertices without data, or 10,000 primitives over one large accessor, is not. With the
#: memory model (~320 bytes a triangle at peak), 1 MiB of glTF stays within ~1 GiB.
AMPLIFICATION = 16
#: The smallest a stored element takes: a float32 position.
BYTES_PER_ELEMENT = 12
#: Elements a file may materialise whatever its size (tiny meshes instanced often, zeros of a sparse base).
FREE_ELEMENTS = 1_000_000
#: Two bytes a number: the smallest a text format writes one in (a digit and a separator).
TEXT_BYTES_PER_NUMBER = 2
#: LZF (PCD's ``binary_compressed``) writes at most 264 bytes from a 3-byte back-reference.
LZF_MAX_RATIO = 88

_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _refuse(where: str, what: str) -> GeometryError:
    return GeometryError(where, what)


def admit_count(where: str, what: str, count: int, smallest: int, present: int, limit: int | None = None) -> None:
    """Admit ``count`` elements of ``what`` that take at least ``smallest`` bytes each, from
    ``present`` bytes; at most ``limit`` of them."""
    if count < 0:
        raise _refuse(where, f"declares a negative number of {what} ({count})")
    if limit is not None and count > limit:
        raise _refuse(where, f"declares {count} {what}, more than {limit}")
    if count * smallest > present:
        raise _refuse(where, f"declares {count} {what} (at least {count * smallest} bytes) but holds "
                             f"{present} bytes after its header (truncated or malformed)")


def _ply(data: bytes, where: str) -> None:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        return  # not PLY enough to declare anything: the parser says what is wrong
    newline = data.find(b"\n", end)
    body = 0 if newline < 0 else len(data) - newline - 1
    binary = b"binary" in data[:end]
    names: list[str] = []
    counts: dict[str, int] = {}
    rows: dict[str, int] = {}  # each element's smallest row, in bytes
    for line in data[:end].decode("ascii", "replace").splitlines():
        words = line.split()
        if len(words) == 3 and words[0] == "element":
            if not re.fullmatch(r"\d{1,19}", words[2]):
                raise _refuse(where, f"PLY element {words[1]!r} has an invalid count {words[2][:20]!r}")
            names.append(words[1])
            counts[words[1]], rows[words[1]] = int(words[2]), 0
        elif len(words) >= 3 and words[0] == "property" and names:
            listed = words[1] == "list"  # a list of none takes its count alone
            size = _PLY_SIZES.get(words[2] if listed else words[1], 1)
            rows[names[-1]] += size if binary else TEXT_BYTES_PER_NUMBER
    limits = {"vertex": MAX_VERTICES, "face": MAX_FACES}
    for name in names:
        admit_count(where, f"PLY {name} elements", counts[name], max(rows[name], 1), body, limits.get(name))
    needed = sum(counts[n] * max(rows[n], 1) for n in names)
    if needed > body:
        raise _refuse(where, f"declares PLY elements of at least {needed} bytes but holds {body} bytes after its "
                             "header (truncated or malformed)")


def _off(data: bytes, where: str) -> None:
    text = re.sub(rb"#[^\n]*", b"", data[:4096])
    words = text.split()
    if not words or not words[0].upper().endswith(b"OFF"):
        return
    counts = words[1:4]
    if len(counts) < 2 or not all(re.fullmatch(rb"\d{1,19}", c) for c in counts[:2]):
        return
    nv, nf = int(counts[0]), int(counts[1])
    present = len(data)
    admit_count(where, "OFF vertices", nv, 3 * TEXT_BYTES_PER_NUMBER, present, MAX_VERTICES)
    admit_count(where, "OFF faces", nf, 4 * TEXT_BYTES_PER_NUMBER, present - 3 * TEXT_BYTES_PER_NUMBER * nv,
                MAX_FACES)


def _stl(data: bytes, where: str) -> None:
    if data[:5].lower() == b"solid" or len(data) < 84:
        return  # text (read in proportion to it), or too short to declare a count
    (declared,) = struct.unpack_from("<I", data, 80)
    if len(data) < 84 + 50 * declared:
        raise _refuse(where, f"declares {declared} triangles but holds {(len(data) - 84) // 50} (truncated)")


#: The header entries Open3D's PCD parser needs: without one it reads sizes or counts it never set
#: (a 30-byte header without SIZE, or one without POINTS and of TYPE "1", made it allocate past a
#: 1 GiB ceiling).
_PCD_ENTRIES = ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "POINTS", "DATA")
#: The sizes each PCD type may have (F: float, I: signed, U: unsigned).
_PCD_TYPES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}
#: Every keyword a PCD header line may start with. Open3D matches keywords by prefix and reads a
#: value it was not given ("POINTS\x1d9" is a POINTS line without a value to it, and its count is
#: whatever memory held), so a header is admitted only when it reads the same both ways: whole
#: keywords in capitals, each with its values, words split by spaces and tabs, comments only as
#: whole lines.
_PCD_KEYWORDS = frozenset(("VERSION", "FIELDS", "COLUMNS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
                           "VIEWPOINT", "POINTS", "DATA"))
_PCD_HEADER_BYTES = re.compile(rb"[\t\r\n\x20-\x7e]*")


def _pcd_header(header: bytes, where: str) -> dict[str, list[str]]:
    if not _PCD_HEADER_BYTES.fullmatch(header):
        raise _refuse(where, "PCD header holds a byte that is not printable ASCII")
    fields: dict[str, list[str]] = {}
    for line in header.decode("ascii").split("\n"):
        words = re.split(r"[ \t\r]+", line.strip(" \t\r"))
        if not words[0] or words[0].startswith("#"):
            continue
        if words[0] not in _PCD_KEYWORDS or len(words) < 2:
            raise _refuse(where, f"PCD header line {line[:40]!r} is not a keyword with its values")
        fields["FIELDS" if words[0] == "COLUMNS" else words[0]] = words[1:]
    return fields


def _pcd(data: bytes, where: str) -> None:
    head_end = data.find(b"\nDATA")
    line_end = data.find(b"\n", head_end + 1) if head_end >= 0 else -1
    body_start = len(data) if line_end < 0 else line_end + 1
    if head_end < 0:
        raise _refuse(where, "not a PCD file (its header has no DATA)")
    fields = _pcd_header(data[:body_start], where)
    missing = [e for e in _PCD_ENTRIES if e not in fields]
    if missing:
        raise _refuse(where, f"not a PCD file (its header has no {' or '.join(missing)})")
    names, types = fields["FIELDS"], fields["TYPE"]
    try:
        sizes = [int(x) for x in fields["SIZE"]]
        counts = [int(c) for c in fields.get("COUNT", ["1"] * len(names))]
        points, width, height = (int(fields[e][0]) for e in ("POINTS", "WIDTH", "HEIGHT"))
    except ValueError:
        raise _refuse(where, "PCD header has a size or count that is not a number") from None
    if not len(sizes) == len(counts) == len(types) == len(names):
        raise _refuse(where, f"PCD header declares {len(names)} fields with {len(sizes)} sizes, "
                             f"{len(types)} types and {len(counts)} counts")
    if any(t not in _PCD_TYPES or z not in _PCD_TYPES[t] for t, z in zip(types, sizes, strict=True)) \
            or min(counts) < 1:
        raise _refuse(where, "PCD header has a field whose type, size or count is none PCD defines")
    if points < 1 or width * height != points:
        raise _refuse(where, f"PCD header declares {points} points as {width} × {height}")
    row = sum(s * c for s, c in zip(sizes, counts, strict=True))
    body = len(data) - body_start
    kind = fields["DATA"][0].lower()
    if kind == "ascii":
        admit_count(where, "PCD points", points, TEXT_BYTES_PER_NUMBER * sum(counts), body, MAX_VERTICES)
    elif kind == "binary":
        admit_count(where, "PCD points", points, row, body, MAX_VERTICES)
    elif kind == "binary_compressed":
        admit_count(where, "PCD points", points, 0, body, MAX_VERTICES)
        if body < 8:
            raise _refuse(where, "PCD compressed data is truncated")
        compressed, decoded = struct.unpack_from("<II", data, body_start)
        if compressed > body - 8 or decoded != points * row or decoded > LZF_MAX_RATIO * max(compressed, 1):
            raise _refuse(where, f"PCD compressed data declares {decoded} bytes from {compressed}, which "
                                 f"{points} points of {row} bytes and {body - 8} bytes present cannot be")
    else:
        raise _refuse(where, f"PCD DATA {kind[:20]!r} is none of ascii, binary, binary_compressed")


def _none(data: bytes, where: str) -> None:
    """No count in a header: read in proportion to the text (OBJ, XYZ), or admitted by the
    reader itself (glTF's accessors, NPY's shape: :func:`.clouds.npy_header`)."""


#: Each format's admission: ``admit(data, where)`` raises :class:`~pimech.errors.GeometryError`
#: for a header that declares more than the file can hold.
ADMISSIONS: dict[str, Callable[[bytes, str], None]] = {
    "ply": _ply, "obj": _none, "stl": _stl, "off": _off, "glb": _none, "gltf": _none,
    "pcd": _pcd, "xyz": _none, "npy": _none,
}
