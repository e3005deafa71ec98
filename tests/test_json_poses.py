"""JSON pose documents: numbers read exactly, the usual document (msgspec's typed decoder) read
and written as the general path (its untyped one) reads and writes it, and every unusual document
left to the general path."""

from __future__ import annotations

import json
import random
import struct
import tracemalloc

import msgspec
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pimech import _accel, poseio
from pimech.analysis import analyze
from pimech.datasets import bop_convert
from pimech.errors import MalformedPoses, PimechError
from pimech.geometry import Geometry
from pimech.poseio import UNLIMITED, Update, records
from pimech.poseio.records import BopRecordsTable, RecordsTable, parse_json
from tests.support import shapes


def general(data: bytes) -> RecordsTable:
    return RecordsTable(parse_json(data, "s"), "s", b"true" in data or b"false" in data)


def usual(data: bytes) -> RecordsTable:
    """``data`` read by the typed decoder, as :func:`records.read` reads it."""
    assert records.decode(data, "s")[1], data[:200]
    return records.read(data, "s", UNLIMITED)


def number_texts(rng: random.Random, n: int) -> list[str]:
    """Numbers as JSON writers write them, and as people do: reprs of random doubles, short
    decimals, long digit strings, exponents, halfway cases between two doubles."""
    out = []
    for _ in range(n):
        kind = rng.randrange(5)
        if kind == 0:  # any double's shortest text, from its bits
            x = struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]
            if x != x or abs(x) == float("inf") or (x != 0 and not 1e-290 < abs(x) < 1e290):
                x = rng.uniform(-1, 1)
            out.append(repr(x))
        elif kind == 1:  # a pose entry, at full or cut precision
            out.append(f"{rng.uniform(-1, 1):.{rng.randint(1, 17)}g}")
        elif kind == 2:  # 1 to 19 significant digits, any decimal exponent in range
            digits = str(rng.randrange(1, 10 ** rng.randint(1, 19)))
            out.append(f"{'-' if rng.random() < 0.5 else ''}{digits[0]}.{digits[1:] or '0'}e{rng.randint(-280, 280)}")
        elif kind == 3:  # exactly between two doubles (54 significant bits): round half to even
            m = rng.getrandbits(52) | (1 << 52)
            out.append(f"{'-' if rng.random() < 0.5 else ''}{(2 * m + 1) << rng.randint(0, 6)}.0")
        else:  # millimetres with a fixed number of decimals
            out.append(f"{rng.uniform(-3000, 3000):.{rng.randint(0, 9)}f}")
    return out


def assert_read_to_the_bit(texts: list[str]) -> None:
    """``texts`` (a multiple of 12), as the numbers of records, read as Python's ``float()`` reads them."""
    rows = [texts[i:i + 12] for i in range(0, len(texts), 12)]
    doc = "[" + ",".join(f'{{"cam_R_m2c": [{",".join(r[:9])}], "cam_t_m2c": [{",".join(r[9:])}]}}'
                         for r in rows) + "]"
    table = usual(doc.encode())
    rot, tra = table.poses(np.ones(table.size, dtype=bool))
    got = np.concatenate([rot.reshape(-1, 9), tra], axis=1).reshape(-1)
    assert got.view(np.uint64).tolist() == np.array([float(t) for t in texts]).view(np.uint64).tolist()


def test_numbers_are_read_to_the_bit_as_python_reads_them():
    rng = random.Random(24)
    texts = number_texts(rng, 60_000)
    texts += ["0.0", "-0.0", "1e23", "9007199254740993.0", "9007199254740995.0", "0.30000000000000004",
              "1.7976931348623157e290", "123456789012345678.0", "0.1", "1.0000000000000002", "5e-300"]
    texts += [f"{m}e{e}" for m in ("1", "9999999999999999999", "4.9406564584124654") for e in range(-300, 281, 7)]
    assert_read_to_the_bit(texts[: len(texts) // 12 * 12])


def test_numbers_past_one_64_bit_significand_are_read_exactly():
    """Twenty digits and more, zeros leading or trailing, subnormals, whole numbers: to the bit."""
    texts = ["1234567890123456789.0", "0.1234567890123456789", "0.00000000000000000001234",
             "1.0000000000000000000000", "12345678901234567890000e-30", "9999999999999999999e-10",
             "0.99999999999999999990", "1e-20", "1E+5", "1.5e0", "0.0e0", "-0.0e10", "123.456e-2",
             "900719925474099300000e-5", "0.000000000000000000000000000000000000000000000000001",
             "4.9406564584124654e-300", "2.5", "-7", "5e-324", "2.4703282292062328e-324",
             "1.7976931348623157e308", "123456789012345678901234567890.5"]
    assert_read_to_the_bit(texts + texts[: -len(texts) % 12])


def a_pose(rng: np.random.Generator, k: int) -> dict:
    """A record's two poses; every third (``k``) with whole numbers in them."""
    rec: dict = {"cam_R_m2c": Rotation.random(random_state=rng).as_matrix().reshape(-1).tolist(),
                 "cam_t_m2c": (rng.normal(size=3) * 500).tolist()}
    if k % 3 == 0:
        rec["cam_R_m2c"] = [1, 0, 0, 0, -1, 0, 0, 0, -1]
        rec["cam_t_m2c"][2] = int(rec["cam_t_m2c"][2])
    return rec


def scene_document(seed: int) -> dict[str, list[dict]]:
    """A scene_gt.json with what real ones hold and what both paths must keep: other keys (numbers,
    lists of numbers, booleans, null), whole numbers in poses, records without obj_id."""
    rng = np.random.default_rng(seed)
    doc: dict[str, list[dict]] = {}
    for image in range(40):
        recs = []
        for k in range(int(rng.integers(0, 8))):
            rec = {**a_pose(rng, k), "obj_id": int(rng.integers(1, 6))}
            if k % 4 == 1:
                rec.update(visib=True, note=-k - 0.5, gone=None, count=-k, bbox=[image, k, 3, 4])
            if k % 5 == 2:
                del rec["obj_id"]
            recs.append(rec)
        doc[str(image * 3)] = recs
    return doc


def bop_document(seed: int, obj_ids: str) -> dict[str, list[dict]]:
    """A scene_gt.json of BOP's keys only, in BOP's order, with whole numbers in some poses;
    ``obj_ids``: every record names its object ("all"), none does, or some do."""
    rng = np.random.default_rng(seed)
    doc: dict[str, list[dict]] = {}
    for image in range(30):
        recs = []
        for k in range(int(rng.integers(0, 6))):
            rec = a_pose(rng, k)
            if obj_ids == "all" or (obj_ids == "some" and k % 2):
                rec["obj_id"] = int(rng.integers(1, 6))
            recs.append(rec)
        doc[str(image)] = recs
    return doc


def flat(doc: dict[str, list[dict]]) -> list[dict]:
    return [rec for recs in doc.values() for rec in recs]


def an_update(table: RecordsTable, symmetry: bool) -> Update:
    """New poses for the records of odd objects; the others pass through."""
    ids = table.object_ids()
    rows = ids.named & (ids.ids % 2 == 1)
    update = Update.nothing(table.size, symmetry)
    update.rows = rows
    m = int(rows.sum())
    update.rotation[rows] = Rotation.random(m, random_state=np.random.default_rng(3)).as_matrix()
    update.translation[rows] = np.random.default_rng(4).normal(size=(m, 3)) * 300
    if update.sym_index is not None and update.sym_angle_deg is not None:
        update.sym_index[rows] = np.arange(m) % 6
        update.sym_angle_deg[rows] = np.linspace(-179.5, 180.0, m)
    return update


@pytest.mark.parametrize("layout", ["compact", "indent", "body", "list"])
def test_the_usual_document_reads_and_writes_what_the_general_path_does(layout):
    doc = scene_document(7)
    flat = [rec for recs in doc.values() for rec in recs]
    data = {"compact": lambda: json.dumps(doc, separators=(",", ":")), "indent": lambda: json.dumps(doc, indent=3),
            "body": lambda: json.dumps({"poses": flat}), "list": lambda: json.dumps(flat)}[layout]().encode()
    fast, slow = usual(data), general(data)
    assert fast.size == slow.size and fast.scene == slow.scene
    a, b = fast.object_ids(), slow.object_ids()
    for x, y in ((a.ids, b.ids), (a.named, b.named), (a.odd, b.odd)):
        np.testing.assert_array_equal(x, y)
    rows = np.arange(fast.size) % 3 != 1
    for x, y in zip(fast.poses(rows), slow.poses(rows), strict=True):
        assert x.shape == y.shape and x.tobytes() == y.tobytes()
    assert [fast.locate(i) for i in range(0, fast.size, 17)] == [slow.locate(i) for i in range(0, slow.size, 17)]
    for symmetry in (False, True):
        update = an_update(slow, symmetry)
        for pretty in (False, True):
            assert records.write(fast, update, pretty) == records.write(slow, update, pretty)
        if slow.scene:
            assert msgspec.json.encode(fast.symmetries(update)) == msgspec.json.encode(slow.symmetries(update))


def outcome(read, data: bytes) -> list[object]:
    """What reading ``data`` gives: each step's answer (the rows' objects, the poses, the rows of
    object 1, the converted document written back), or the first error."""
    steps: list[object] = []
    try:
        table = read(data)
        ids = table.object_ids()
        steps.append([ids.ids.tolist(), ids.named.tolist(), ids.odd.tolist()])
        steps.append([a.tobytes() for a in table.poses(np.ones(table.size, dtype=bool))])
        steps.append(poseio.select(table, 1).tolist())
        steps.append(records.write(table, an_update(table, symmetry=True), pretty=False))
    except PimechError as exc:
        steps.append(f"{type(exc).__name__}: {exc}")
    return steps


#: (change of a scene_gt.json's text, whether the document stays usual)
CHANGES = [
    (lambda t: t.replace('"note": -1.5', '"note": "caf\\u00e9"', 1), True),  # a string beside the poses
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": "abc", "x": [', 1), True),  # a string for a pose
    (lambda t: t.replace('"note": -1.5', '"note": {"a": 1}', 1), False),  # an object beside the poses
    (lambda t: t.replace('"note": -1.5', '"note": [[1]]', 1), False),  # nested lists beside the poses
    (lambda t: t.replace('"cam_R_m2c": [', '"cam_R_m2c": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "x": [', 1), False),
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": [1e400, ', 1), False),  # past the float range
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": [NaN, ', 1), False),  # not JSON
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": [01, ', 1), False),  # not JSON
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": [true, ', 1), False),  # a boolean in a pose
    (lambda t: t.replace('"obj_id": ', '"obj_id": 99999999999999999999999, "x": ', 1), True),  # past 64 bits
    (lambda t: t[:-1], False),  # cut short
    (lambda t: t + "]", False),  # something after the document
    (lambda t: t.replace('"obj_id": ', '"obj_id": 2, "obj_id": ', 1), True),  # a key twice
    (lambda t: t.replace('"obj_id": ', '"obj_id": 1.0, "x": ', 1), True),  # an obj_id that is no whole number
    (lambda t: t.replace('"obj_id": ', '"obj_id": null, "x": ', 1), True),
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": [0, ', 1), True),  # four numbers
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": 5, "x": [', 1), True),  # a number for a pose
    (lambda t: t.replace('"cam_t_m2c": [', '"x": [', 1), True),  # no translation
    (lambda t: t.replace("[1, 0, 0, 0, -1", "[1, -0, 0, 0, -1", 1), True),
    (lambda t: t.replace('"cam_t_m2c": [', '"cam_t_m2c": [12345678901234567890.5, ', 1), True),  # 21 digits
    (lambda t: t.replace('"obj_id": ', '"sym_index": 1, "obj_id": ', 1), True),  # canonical labels already
    (lambda t: t.replace('{"0": [', '{"0": [], "0": [', 1), True),  # an image twice
    (lambda t: t.replace('{"0": [', '{"poses": [], "0": [', 1), True),  # a body's key among images
    (lambda t: t.replace('{"0": [', '{"0": [1, ', 1), True),  # a number for a record
    (lambda t: t.replace('{"0": [', '{"0": null, "1": [', 1), True),  # null for an image
]


@pytest.mark.parametrize(("change", "stays_usual"), CHANGES, ids=lambda _: "")
def test_every_document_reads_and_writes_as_the_general_path_reads_and_writes_it(change, stays_usual):
    """The typed decoder takes the usual document, with its odd records (the table then names them
    as the general path does), and leaves any other to the general path."""
    text = json.dumps(scene_document(5))
    changed = change(text)
    assert changed != text
    data = changed.encode()
    try:
        usual_document = records.decode(data, "s")[1]
    except PimechError:
        usual_document = False
    assert usual_document == stays_usual
    assert outcome(lambda d: records.read(d, "s", UNLIMITED), data) == outcome(general, data)


@pytest.mark.parametrize("document", [scene_document, lambda seed: bop_document(seed, "some")])
def test_a_scene_converts_to_the_same_files_by_either_path(tmp_path, monkeypatch, document):
    src = tmp_path / "train" / "000000" / "scene_gt.json"
    src.parent.mkdir(parents=True)
    src.write_bytes(json.dumps(document(11)).encode())
    vertices, faces = shapes.prism(6, 20.0, 30.0)
    prism = analyze(Geometry(vertices, faces))  # D6: canonical labels with a symmetry applied
    reports = {1: prism, 3: prism}  # objects 2, 4 and 5, and records without obj_id, pass through
    out = {}
    for name in ("usual", "general"):
        if name == "general":
            monkeypatch.setattr(records, "decode", lambda data, where: (parse_json(data, where), False))
            monkeypatch.setattr(records, "bop_table", lambda data, where: None)
        result = bop_convert.convert_scene(str(src), str(tmp_path / name), reports, "canonicalize", "model", False,
                                           _accel.COMPILED_MIN_JSON_BYTES)
        assert result.error is None and result.converted > 0
        out[name] = {p.name: p.read_bytes() for p in (tmp_path / name).iterdir()}
    assert out["usual"] == out["general"]


@pytest.mark.parametrize("body", [
    b"[" + b"{" * 400_000 + b'"cam_R_m2c"' * 40_000,  # braces and rotation keys by the hundred thousand
    b'[{"cam_R_m2c": [' + b":" * 600_000 + b"]}]",  # colons
    b"{" + b'"":[' * 200_000,  # lists after colons, by the hundred thousand
    b"[" * 200_000 + b"]" * 200_000,  # lists in lists
])
def test_a_hostile_document_is_named_in_no_more_memory_than_a_few_times_its_size(body):
    tracemalloc.start()
    try:
        with pytest.raises(MalformedPoses):
            records.read(body, "s", UNLIMITED)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= 5 * len(body)


BOP_LAYOUTS = {
    "scene": lambda doc: json.dumps(doc),
    "compact scene": lambda doc: json.dumps(doc, separators=(",", ":")),
    "indented scene": lambda doc: json.dumps(doc, indent=2),
    "body": lambda doc: json.dumps({"poses": flat(doc)}),
    "body and reference": lambda doc: json.dumps({"reference": [0, 1, 0, -1, 0, 0, 0, 0, 1], "poses": flat(doc)}),
    "list": lambda doc: json.dumps(flat(doc), separators=(", ", " : ")),
}


def every_row(table: RecordsTable, symmetry: bool) -> Update:
    """New poses for every row, as the service converts."""
    update = Update.nothing(table.size, symmetry)
    update.rows[:] = True
    update.rotation[:] = Rotation.random(table.size, random_state=np.random.default_rng(5)).as_matrix()
    update.translation[:] = np.random.default_rng(6).normal(size=(table.size, 3)) * 300
    if update.sym_index is not None and update.sym_angle_deg is not None:
        update.sym_index[:] = np.arange(table.size) % 4
        update.sym_angle_deg[:] = np.linspace(-90.0, 270.0, table.size)
    return update


def everything(read, data: bytes) -> list[object]:
    """:func:`outcome`, and the document written back after every row is converted, with and
    without symmetry, compact and indented, and how rows are named."""
    steps = outcome(read, data)
    table = read(data)
    for symmetry in (False, True):
        for pretty in (False, True):
            steps.append(records.write(table, every_row(table, symmetry), pretty))
    steps.append([table.locate(i) for i in range(0, table.size, 7)] + [table.reference])
    return steps


def read_any(data: bytes) -> RecordsTable:
    return records.read(data, "s", UNLIMITED)


@pytest.mark.parametrize("obj_ids", ["all", "none", "some"])
@pytest.mark.parametrize("layout", list(BOP_LAYOUTS))
def test_a_document_of_bop_records_reads_and_writes_what_the_general_path_does(layout, obj_ids):
    data = BOP_LAYOUTS[layout](bop_document(3, obj_ids)).encode()
    assert isinstance(read_any(data), BopRecordsTable)
    assert everything(read_any, data) == everything(general, data)


def reorder(doc: dict[str, list[dict]], keys: tuple[str, ...]) -> dict[str, list[dict]]:
    """``doc`` with its fourth record's keys in the order ``keys`` (given an obj_id if it has none)."""
    out = json.loads(json.dumps(doc))
    rec = flat(out)[3]
    rec.setdefault("obj_id", 2)
    values = dict(rec)
    rec.clear()
    rec.update({key: values[key] for key in keys})
    return out


#: Documents of BOP's keys where one record, or an image, breaks BOP's order (or the text's
#: whitespace), each with whether the Struct path still reads it (None: either may)
_TWICE = '"cam_t_m2c": [9, 9, 9], "cam_R_m2c": [1, 2, 3, 4, 5, 6, 7, 8, 9], "cam_t_m2c": ['
OUT_OF_ORDER = [
    (lambda doc: json.dumps(reorder(doc, ("cam_t_m2c", "cam_R_m2c", "obj_id"))), False),
    (lambda doc: json.dumps(reorder(doc, ("cam_R_m2c", "obj_id", "cam_t_m2c"))), False),
    (lambda doc: json.dumps(reorder(doc, ("obj_id", "cam_R_m2c", "cam_t_m2c"))), False),
    (lambda doc: json.dumps(reorder(doc, ("cam_R_m2c", "cam_t_m2c", "obj_id"))), True),
    (lambda doc: json.dumps(doc).replace('{"cam_R_m2c"', '{ "cam_R_m2c"', 2)  # the second record's whitespace
     .replace('{ "cam_R_m2c"', '{"cam_R_m2c"', 1), False),  # before its first key
    (lambda doc: json.dumps(doc).replace('], "cam_t_m2c"', '],"cam_t_m2c"', 1), None),  # and before its second
    (lambda doc: json.dumps({"cam_R_m2c": [], **reorder(doc, ("cam_t_m2c", "cam_R_m2c", "obj_id"))}), False),
    (lambda doc: json.dumps({**reorder(doc, ("cam_R_m2c", "obj_id", "cam_t_m2c")), "cam_t_m2c": []}), False),
    (lambda doc: json.dumps(doc).replace('"cam_t_m2c": [', _TWICE, 1), None),  # keys twice: first places, last values
]


@pytest.mark.parametrize("obj_ids", ["all", "none"])
@pytest.mark.parametrize(("text", "struct_path"), OUT_OF_ORDER, ids=lambda _: "")
def test_a_record_out_of_bop_order_is_written_in_its_own(text, struct_path, obj_ids):
    data = text(bop_document(8, obj_ids)).encode()
    if struct_path is not None:
        assert isinstance(read_any(data), BopRecordsTable) == struct_path
    assert everything(read_any, data) == everything(general, data)
