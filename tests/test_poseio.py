"""The pose-format table: every format converts the same poses to the same numbers,
keeps what it does not convert, takes a reference, and names the bad row."""

import io
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pimech
from pimech import poseio
from pimech.errors import MalformedPoses, OptionError, PoseError, TooLarge
from tests.support import shapes

pa = pytest.importorskip("pyarrow")


@pytest.fixture(scope="module")
def hexagon():
    v, f = shapes.prism(6)
    return pimech.analyze((v * 30 + [100.0, -40.0, 250.0], f))


def poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return Rotation.random(n, random_state=rng).as_matrix(), rng.normal(size=(n, 3)) * 300


def encoded(fmt, r, t, obj_ids=None):
    """``r, t`` in format ``fmt`` (with an ``obj_id`` per row where the format has one)."""
    if fmt.family == "records":
        recs = [{"cam_R_m2c": a.reshape(9).tolist(), "cam_t_m2c": b.tolist(), "note": i}
                for i, (a, b) in enumerate(zip(r, t, strict=True))]
        for rec, obj in zip(recs, obj_ids if obj_ids is not None else [], strict=False):
            rec["obj_id"] = obj
        return json.dumps(recs).encode()
    if fmt.family == "rows":
        buf = io.BytesIO()
        np.save(buf, np.concatenate([r.reshape(-1, 9), t], axis=1))
        return buf.getvalue()
    columns = {"cam_R_m2c": pa.FixedSizeListArray.from_arrays(pa.array(r.reshape(-1)), 9),
               "cam_t_m2c": pa.FixedSizeListArray.from_arrays(pa.array(t.reshape(-1)), 3),
               "note": pa.array(range(len(r)))}
    if obj_ids is not None:
        columns["obj_id"] = pa.array(obj_ids, pa.int64())
    table = pa.table(columns)
    sink = pa.BufferOutputStream()
    if fmt.name == "parquet":
        import pyarrow.parquet as pq

        pq.write_table(table, sink)
    else:
        with (pa.ipc.new_stream if fmt.name == "arrow-stream" else pa.ipc.new_file)(sink, table.schema) as w:
            w.write_table(table)
    return bytes(sink.getvalue())


def decoded(fmt, data):
    """``(R, t, sym_index or None, note or None)`` of a written table."""
    if fmt.family == "records":
        recs = json.loads(data)
        idx = [rec.get("sym_index", -1) for rec in recs] if any("sym_index" in rec for rec in recs) else None
        return (np.array([rec["cam_R_m2c"] for rec in recs]).reshape(-1, 3, 3),
                np.array([rec["cam_t_m2c"] for rec in recs]), idx, [rec["note"] for rec in recs])
    if fmt.family == "rows":
        rows = np.load(io.BytesIO(data))
        idx = rows[:, 12].astype(int).tolist() if rows.shape[1] == 14 else None
        return rows[:, :9].reshape(-1, 3, 3), rows[:, 9:12], idx, None
    table = poseio.read_bytes(data, fmt).table
    idx = table.column("sym_index").to_pylist() if "sym_index" in table.column_names else None
    return (np.array(table.column("cam_R_m2c").to_pylist()).reshape(-1, 3, 3),
            np.array(table.column("cam_t_m2c").to_pylist()), idx, table.column("note").to_pylist())


FORMATS = list(poseio.POSE_FORMATS.values())


def test_every_suffix_and_served_media_type_names_its_entry():
    for fmt in FORMATS:
        for suffix in fmt.suffixes:
            assert poseio.format_of_path(f"poses{suffix.upper()}") is fmt
        for media in fmt.media_types:
            assert poseio.format_of_media_type(media) is (fmt if fmt.served else None)
    with pytest.raises(OptionError, match="suffixes"):
        poseio.format_of_path("poses.csv")


@pytest.mark.parametrize("fmt", FORMATS, ids=[f.name for f in FORMATS])
@pytest.mark.parametrize("operation", pimech.OPERATIONS)
def test_every_format_gives_the_library_s_numbers(hexagon, fmt, operation):
    r, t = poses(40, seed=1)
    reference = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix() if operation == "canonicalize" else None
    table = poseio.read_bytes(encoded(fmt, r, t), fmt)
    update = poseio.convert_table(table, hexagon, operation, reference=reference)
    got_r, got_t, idx, note = decoded(fmt, poseio.write_as(table, update, fmt))
    want = pimech.convert(hexagon, operation, r, t, reference=reference)
    np.testing.assert_allclose(got_r, want.rotation, atol=1e-12)
    np.testing.assert_allclose(got_t, want.translation, atol=1e-9)
    if operation == "canonicalize":
        assert idx == want.sym_index.tolist()
    if note is not None:
        assert note == list(range(40))  # other keys and columns are kept


@pytest.mark.parametrize("fmt", [f for f in FORMATS if f.family != "rows"], ids=lambda f: f.name)
def test_rows_of_other_objects_pass_through(hexagon, fmt):
    r, t = poses(12, seed=2)
    ids = [3, 5] * 6
    table = poseio.read_bytes(encoded(fmt, r, t, ids), fmt)
    update = poseio.convert_table(table, hexagon, "canonicalize", obj_id=5)
    got_r, got_t, idx, _ = decoded(fmt, poseio.write_as(table, update, fmt))
    mine = np.array(ids) == 5
    want = pimech.convert(hexagon, "canonicalize", r[mine], t[mine])
    np.testing.assert_allclose(got_r[mine], want.rotation, atol=1e-12)
    np.testing.assert_array_equal(got_r[~mine], r[~mine])
    np.testing.assert_array_equal(got_t[~mine], t[~mine])
    assert [idx[i] for i in np.flatnonzero(~mine)] == [-1] * 6
    with pytest.raises(PoseError, match="several objects"):
        poseio.convert_table(table, hexagon, "to-principal")
    with pytest.raises(PoseError, match="no record has obj_id 4"):
        poseio.convert_table(table, hexagon, "to-principal", obj_id=4)


@pytest.mark.parametrize("fmt", FORMATS, ids=[f.name for f in FORMATS])
def test_a_bad_pose_is_named_by_its_row(hexagon, fmt):
    r, t = poses(9, seed=3)
    r[6] = r[6] @ np.diag([1.0, 1.0, -1.0])
    table = poseio.read_bytes(encoded(fmt, r, t), fmt, where="in.x")
    with pytest.raises(PoseError, match=r"in\.x: poses\[6\]: .*determinant") as info:
        poseio.convert_table(table, hexagon, "to-principal")
    assert info.value.index == 6


def test_json_records_odd_object_ids_are_named(hexagon):
    """Only an obj_id that is a 64-bit integer names an object: a boolean, a float, a string, a
    null or an integer past 64 bits is an odd id, and a conversion names its record."""
    fmt = poseio.POSE_FORMATS["json"]
    r, t = poses(8, seed=5)
    odd = [True, 1.0, "1", None, 2**63, -(2**63) - 1]
    body = encoded(fmt, r, t, [1, *odd])  # the last record names none
    recs = json.loads(body)
    table = poseio.read_bytes(body, fmt)
    ids = table.object_ids()
    assert ids.named.tolist() == [True] * 7 + [False]
    assert ids.odd.tolist() == [False] + [True] * 6 + [False]
    assert ids.ids[0] == 1
    with pytest.raises(PoseError, match=r"poses\[1\]: obj_id must be a whole number"):
        poseio.convert_table(table, hexagon, "to-principal", obj_id=1)
    every = json.dumps([{**recs[0], "obj_id": 1}, {**recs[1], "obj_id": 2**63}]).encode()
    assert poseio.read_bytes(every, fmt).object_ids().odd.tolist() == [False, True]  # integers, one too large
    plain = json.dumps([{**rec, "obj_id": 7 + i} for i, rec in enumerate(recs)]).encode()
    ids = poseio.read_bytes(plain, fmt).object_ids()
    assert ids.ids.tolist() == list(range(7, 15)) and ids.named.all() and not ids.odd.any()


def test_json_rotations_flat_or_in_rows_mixed(hexagon):
    """Rotations of 9 numbers and of 3 rows may be mixed in one document; a record of another
    length, or with a string or a boolean in it, is named."""
    fmt = poseio.POSE_FORMATS["json"]
    r, t = poses(6, seed=6)
    recs = [{"cam_R_m2c": a.tolist() if i % 2 else a.reshape(9).tolist(), "cam_t_m2c": b.tolist()}
            for i, (a, b) in enumerate(zip(r, t, strict=True))]
    table = poseio.read_bytes(json.dumps(recs).encode(), fmt)
    got = table.poses(np.ones(6, bool))
    np.testing.assert_array_equal(got[0], r)
    np.testing.assert_array_equal(got[1], t)
    for bad in ([1.0] * 8, [1.0] * 10, ["1"] * 9, [True] + [0.0] * 8, "123456789", 7):
        broken = [dict(rec) for rec in recs]
        broken[4]["cam_R_m2c"] = bad
        table = poseio.read_bytes(json.dumps(broken).encode(), fmt)
        with pytest.raises(PoseError, match=r"poses\[4\]") as info:
            table.poses(np.ones(6, bool))
        assert info.value.index == 4, bad


def test_a_scene_gt_names_image_and_record(hexagon):
    r, t = poses(4, seed=4)
    r[3] = r[3] * 1.1
    recs = [{"cam_R_m2c": a.reshape(9).tolist(), "cam_t_m2c": b.tolist(), "obj_id": 1}
            for a, b in zip(r, t, strict=True)]
    data = json.dumps({"0": recs[:2], "7": recs[2:]}).encode()
    table = poseio.read_bytes(data, poseio.POSE_FORMATS["json"], where="scene_gt.json")
    with pytest.raises(PoseError, match=r"scene_gt\.json: image 7, record 1: .*orthonormal"):
        poseio.convert_table(table, hexagon, "to-principal", obj_id=1)


def test_reference_comes_from_the_caller_or_the_body_not_both(hexagon):
    r, t = poses(40, seed=5)
    reference = Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix()
    recs = json.loads(encoded(poseio.POSE_FORMATS["json"], r, t))
    body = json.dumps({"poses": recs, "reference": reference.reshape(9).tolist()}).encode()
    table = poseio.read_bytes(body, poseio.POSE_FORMATS["json"])
    update = poseio.convert_table(table, hexagon, "canonicalize")
    want = pimech.convert(hexagon, "canonicalize", r, t, reference=reference)
    np.testing.assert_allclose(update.rotation, want.rotation, atol=1e-12)
    assert (update.sym_index != pimech.convert(hexagon, "canonicalize", r, t).sym_index).any()
    with pytest.raises(OptionError, match="given twice"):
        poseio.convert_table(table, hexagon, "canonicalize", reference=np.eye(3))
    with pytest.raises(OptionError, match="9 numbers"):
        pimech.labels.parse_reference("1,0,0")


@pytest.mark.parametrize("fmt", [f for f in FORMATS if f.served], ids=lambda f: f.name)
def test_served_formats_refuse_too_many_rows_and_garbage(fmt):
    r, t = poses(30, seed=6)
    with pytest.raises(TooLarge) as info:
        poseio.read_bytes(encoded(fmt, r, t), fmt, poseio.Limits(poses=29))
    assert info.value.limit == 29
    with pytest.raises(MalformedPoses):
        poseio.read_bytes(b"\x93NUMPY garbage {" if fmt.family == "rows" else b"{garbage", fmt)
