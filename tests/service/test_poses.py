"""Batch pose endpoints: JSON and NPY agree with the library; bad poses are 422."""

from __future__ import annotations

import io

import httpx
import numpy as np
import pytest

import pimech
from tests.support import shapes
from tests.support.servers import Server, npy_bytes, ply_bytes, pose_records, problem


@pytest.fixture(scope="module")
def hexagon(server: Server):
    v, f = shapes.prism(6)
    v = v * 30 + [100.0, -40.0, 250.0]
    data = ply_bytes(v, f)
    report = httpx.post(server.url + "/v1/objects", content=data, headers={"content-type": "model/ply"},
                        timeout=60).json()
    return report["object_id"], pimech.analyze(data, format="ply", name="<upload>")


@pytest.mark.parametrize("op", ["to-principal", "to-original", "canonicalize"])
def test_json_and_npy_agree_with_library(server: Server, hexagon, op):
    oid, lib = hexagon
    records, r, t = pose_records(500, seed=1)
    js = httpx.post(f"{server.url}/v1/objects/{oid}/poses/{op}", json={"poses": records}, timeout=60)
    assert js.status_code == 200, js.text
    out = js.json()["poses"]
    assert all(o["obj_id"] == 1 for o in out)
    got_r = np.array([o["cam_R_m2c"] for o in out]).reshape(-1, 3, 3)
    got_t = np.array([o["cam_t_m2c"] for o in out])
    if op == "to-principal":
        want_r, want_t = lib.to_principal(r, t)
    elif op == "to-original":
        want_r, want_t = lib.to_original(r, t)
    else:
        want_r, want_t, extra = lib.canonicalize_labels(r, t)
        assert [o["sym_index"] for o in out] == [e["sym_index"] for e in extra]
    np.testing.assert_allclose(got_r, want_r, atol=1e-12)
    np.testing.assert_allclose(got_t, want_t, atol=1e-9)
    arr = np.column_stack([r.reshape(-1, 9), t])
    nb = httpx.post(f"{server.url}/v1/objects/{oid}/poses/{op}", content=npy_bytes(arr),
                    headers={"content-type": "application/x-npy"}, timeout=60)
    assert nb.status_code == 200 and nb.headers["content-type"] == "application/x-npy"
    res = np.load(io.BytesIO(nb.content))
    assert res.shape == (500, 14 if op == "canonicalize" else 12)
    np.testing.assert_allclose(res[:, :9].reshape(-1, 3, 3), want_r, atol=1e-12)
    np.testing.assert_allclose(res[:, 9:12], want_t, atol=1e-9)


def test_canonicalize_model_frame(server: Server, hexagon):
    oid, lib = hexagon
    records, r, t = pose_records(20, seed=2)
    out = httpx.post(f"{server.url}/v1/objects/{oid}/poses/canonicalize", params={"frame": "model"},
                     json={"poses": records}).json()["poses"]
    want_r, _, _ = lib.canonicalize_labels(r, t, frame="model")
    np.testing.assert_allclose(np.array([o["cam_R_m2c"] for o in out]).reshape(-1, 3, 3), want_r,
                               atol=1e-12)


BAD = {
    "non_orthonormal": (lambda rec: rec.__setitem__("cam_R_m2c", [x * 1.1 for x in rec["cam_R_m2c"]]),
                        "not orthonormal"),
    "det_minus_one": (lambda rec: rec.__setitem__("cam_R_m2c", [1, 0, 0, 0, 1, 0, 0, 0, -1]), "determinant"),
    "wrong_shape": (lambda rec: rec.__setitem__("cam_R_m2c", [1, 0, 0]), "needs cam_R_m2c"),
    "nan": (lambda rec: rec.__setitem__("cam_t_m2c", [0, float("nan"), 0]), "non-finite"),
    "missing": (lambda rec: rec.pop("cam_t_m2c"), "needs cam_R_m2c"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_poses_are_422_with_index(server: Server, hexagon, case):
    oid, _ = hexagon
    records, _, _ = pose_records(6, seed=3)
    mutate, message = BAD[case]
    mutate(records[4])
    import json as _json

    body = _json.dumps({"poses": records}).replace("NaN", "NaN")
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/to-principal", content=body,
                   headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    problem = r.json()
    assert problem["index"] == 4 and message in problem["detail"]


def test_pose_limits_and_media(server: Server, hexagon):
    oid, _ = hexagon
    records, _, _ = pose_records(3)
    too_many = np.zeros((1001, 12))
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/to-principal", content=npy_bytes(too_many),
                   headers={"content-type": "application/x-npy"})
    assert r.status_code == 413 and r.json()["limit"] == 1000
    many, _, _ = pose_records(1001)
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/canonicalize", json={"poses": many})
    assert r.status_code == 413
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/to-principal", content=b"<xml/>",
                   headers={"content-type": "application/xml"})
    assert r.status_code == 415
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/to-principal", content=b"{oops",
                   headers={"content-type": "application/json"})
    assert r.status_code == 400 and r.json()["status"] == 400
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/to-principal", content=npy_bytes(np.zeros((3, 7))),
                   headers={"content-type": "application/x-npy"})
    assert r.status_code == 422
    r = httpx.post(f"{server.url}/v1/objects/{'0' * 32}/poses/canonicalize", json={"poses": records})
    assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"


def arrow_stream(records, extra=None) -> bytes:
    import pyarrow as pa

    columns = {"cam_R_m2c": pa.FixedSizeListArray.from_arrays(
                   pa.array(np.ravel([r["cam_R_m2c"] for r in records]).astype(float)), 9),
               "cam_t_m2c": pa.FixedSizeListArray.from_arrays(
                   pa.array(np.ravel([r["cam_t_m2c"] for r in records]).astype(float)), 3),
               **(extra or {})}
    table = pa.table(columns)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        for batch in table.to_batches(max_chunksize=100):
            writer.write_batch(batch)
    return bytes(sink.getvalue())


@pytest.mark.parametrize("op", ["to-principal", "to-original", "canonicalize"])
def test_arrow_agrees_with_json_and_keeps_columns(server: Server, hexagon, op):
    import pyarrow as pa

    oid, _ = hexagon
    records, _, _ = pose_records(300, seed=7)
    labels = [f"image-{i}" for i in range(300)]
    body = arrow_stream(records, {"label": pa.array(labels), "score": pa.array(np.linspace(0, 1, 300))})
    r = httpx.post(f"{server.url}/v1/objects/{oid}/poses/{op}", content=body,
                   headers={"content-type": "application/vnd.apache.arrow.stream"}, timeout=60)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/vnd.apache.arrow.stream"
    table = pa.ipc.open_stream(r.content).read_all()
    assert table.column("label").to_pylist() == labels
    np.testing.assert_allclose(table.column("score").to_numpy(), np.linspace(0, 1, 300))
    js = httpx.post(f"{server.url}/v1/objects/{oid}/poses/{op}", json={"poses": records}, timeout=60).json()["poses"]
    np.testing.assert_allclose(np.asarray(table.column("cam_R_m2c").to_pylist()),
                               [p["cam_R_m2c"] for p in js], atol=1e-12)
    np.testing.assert_allclose(np.asarray(table.column("cam_t_m2c").to_pylist()),
                               [p["cam_t_m2c"] for p in js], atol=1e-12)
    if op == "canonicalize":
        assert table.column("sym_index").to_pylist() == [p["sym_index"] for p in js]
        np.testing.assert_allclose(table.column("sym_angle_deg").to_numpy(), [p["sym_angle_deg"] for p in js])


def test_arrow_limits_and_errors(server: Server, hexagon):
    oid, _ = hexagon
    url = f"{server.url}/v1/objects/{oid}/poses/to-principal"
    headers = {"content-type": "application/vnd.apache.arrow.stream"}
    records, _, _ = pose_records(1200)  # the module server allows 1000 poses
    p = problem(httpx.post(url, content=arrow_stream(records), headers=headers, timeout=60), 413)
    assert p["limit"] == 1000
    problem(httpx.post(url, content=b"not arrow", headers=headers), 400)
    import pyarrow as pa

    sink = pa.BufferOutputStream()
    table = pa.table({"x": [1, 2]})
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    p = problem(httpx.post(url, content=bytes(sink.getvalue()), headers=headers), 422)
    assert "cam_R_m2c" in p["detail"]


def test_reference_works_in_every_served_format(server: Server, hexagon):
    from scipy.spatial.transform import Rotation

    oid, lib = hexagon
    records, r, t = pose_records(60, seed=11)
    reference = Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix()
    text = ",".join(f"{x:.17g}" for x in reference.reshape(9))
    url = f"{server.url}/v1/objects/{oid}/poses/canonicalize"
    want = pimech.convert(lib, "canonicalize", r, t, reference=reference)
    assert (want.sym_index != pimech.convert(lib, "canonicalize", r, t).sym_index).any()
    body = httpx.post(url, json={"poses": records, "reference": reference.reshape(9).tolist()}, timeout=60)
    query = httpx.post(url, params={"reference": text}, json={"poses": records}, timeout=60)
    rows = httpx.post(url, params={"reference": text}, content=npy_bytes(np.c_[r.reshape(-1, 9), t]),
                      headers={"content-type": "application/x-npy"}, timeout=60)
    arrow = httpx.post(url, params={"reference": text}, content=arrow_stream(records),
                       headers={"content-type": "application/vnd.apache.arrow.stream"}, timeout=60)
    for answer in (body, query, rows, arrow):
        assert answer.status_code == 200, answer.text
    import pyarrow as pa

    table = pa.ipc.open_stream(arrow.content).read_all()
    for got in ([p["sym_index"] for p in body.json()["poses"]], [p["sym_index"] for p in query.json()["poses"]],
                np.load(io.BytesIO(rows.content))[:, 12].astype(int).tolist(), table.column("sym_index").to_pylist()):
        assert list(got) == want.sym_index.tolist()
    twice = httpx.post(url, params={"reference": text}, json={"poses": records, "reference": text.split(",")})
    assert "given twice" in problem(twice, 422)["detail"]
    assert "9 numbers" in problem(httpx.post(url, params={"reference": "1,2"}, json={"poses": records}), 422)["detail"]
