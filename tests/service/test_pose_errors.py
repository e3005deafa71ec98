"""``POST /v1/objects/{id}/poses/errors``: MSSD and MSPD of an Arrow table of estimates, equal to
the library's on the uploaded model's vertices and detected symmetries; bad tables are problems."""

from __future__ import annotations

import sqlite3

import httpx
import numpy as np
import pyarrow as pa
import pytest
from scipy.spatial.transform import Rotation

import pimech
from pimech import metrics
from pimech.client import Client, errors_stream
from pimech.io import load_bytes
from pimech.store import points_key
from tests.support import shapes
from tests.support.servers import Server, ply_bytes, problem

ARROW = "application/vnd.apache.arrow.stream"
K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


@pytest.fixture(scope="module")
def cylinder(server: Server):
    v, f = shapes.cylinder()
    data = ply_bytes(v * 40 + [5.0, -3.0, 2.0], f)
    report = httpx.post(server.url + "/v1/objects", content=data, headers={"content-type": "model/ply"},
                        timeout=60).json()
    lib = pimech.analyze(data, format="ply", name="<upload>")
    assert lib.symmetry.name == "D_inf"
    return report["object_id"], data, lib


def estimates(n: int, seed: int):
    rng = np.random.default_rng(seed)
    rg = Rotation.random(n, random_state=rng).as_matrix()
    tg = np.c_[rng.normal(size=(n, 2)) * 40, rng.uniform(400, 900, n)]
    re_ = rg @ Rotation.from_rotvec(rng.normal(size=(n, 3)) * 0.1).as_matrix()
    return re_, tg + rng.normal(size=(n, 3)) * 5, rg, tg


def post(server: Server, oid: str, body: bytes, content_type: str = ARROW) -> httpx.Response:
    return httpx.post(f"{server.url}/v1/objects/{oid}/poses/errors", content=body,
                      headers={"content-type": content_type}, timeout=60)


def test_errors_equal_the_librarys_and_other_columns_are_kept(server: Server, cylinder):
    oid, data, lib = cylinder
    re_, te_, rg, tg = estimates(200, 1)
    sym = metrics.Symmetries.from_bop(lib.bop_symmetries())
    points = load_bytes(data, "ply", "<upload>").vertices
    with Client(server.url) as client:
        got = client.errors(oid, re_, te_, rg, tg, K)
    np.testing.assert_allclose(got["mssd"], metrics.mssd(re_, te_, rg, tg, points, sym), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got["mspd"], metrics.mspd(re_, te_, rg, tg, K, points, sym), rtol=1e-12, atol=1e-9)
    assert got["mssd"].min() > 0.5  # noisy estimates: errors that a wrong answer would not match
    table = pa.ipc.open_stream(errors_stream(re_, te_, rg, tg)).read_all()
    table = table.append_column("gt_id", pa.array(np.arange(200)))
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    r = post(server, oid, sink.getvalue().to_pybytes())
    assert r.status_code == 200 and r.headers["content-type"] == ARROW
    answer = pa.ipc.open_stream(r.content).read_all()
    assert answer.column_names == [*table.column_names, "mssd"]  # no camera, no MSPD
    assert answer.column("gt_id").to_pylist() == list(range(200))
    np.testing.assert_array_equal(answer.column("mssd").to_numpy(), got["mssd"])


def test_an_estimate_moved_by_a_symmetry_has_no_error(server: Server, cylinder):
    oid, _, lib = cylinder
    _, _, rg, tg = estimates(50, 2)
    axis, offset = (np.asarray(c, float) for c in lib.bop_symmetries()["symmetries_continuous"][0].values())
    turn = Rotation.from_rotvec(np.outer(np.linspace(0.3, 6.0, 50), axis / np.linalg.norm(axis))).as_matrix()
    re_ = rg @ turn
    te_ = tg + np.einsum("nij,j->ni", rg, offset) - np.einsum("nij,nj->ni", re_, np.broadcast_to(offset, (50, 3)))
    with Client(server.url) as client:
        got = client.errors(oid, re_, te_, rg, tg, K)
    assert got["mssd"].max() < 1e-6 and got["mspd"].max() < 1e-6


def test_bad_tables_are_problems(server: Server, cylinder):
    oid, _, _ = cylinder
    re_, te_, rg, tg = estimates(5, 3)
    problem(post(server, oid, b'{"poses": []}', "application/json"), 415)
    no_estimate = pa.table({"cam_R_m2c": pa.FixedSizeListArray.from_arrays(pa.array(rg.reshape(-1)), 9),
                            "cam_t_m2c": pa.FixedSizeListArray.from_arrays(pa.array(tg.reshape(-1)), 3)})
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, no_estimate.schema) as writer:
        writer.write_table(no_estimate)
    assert "no R column" in problem(post(server, oid, sink.getvalue().to_pybytes()), 422)["detail"]
    skewed = re_.copy()
    skewed[3] *= 2.0
    body = problem(post(server, oid, errors_stream(skewed, te_, rg, tg)), 422)
    assert body["index"] == 3
    camera = np.broadcast_to(K, (5, 3, 3)).copy()
    camera[2, 0, 0] = np.nan
    assert problem(post(server, oid, errors_stream(re_, te_, rg, tg, camera)), 422)["index"] == 2
    problem(post(server, oid, b"not arrow at all"), 400)  # malformed, as for every pose body
    problem(post(server, "f" * 32, errors_stream(re_, te_, rg, tg)), 404)
    many = estimates(1001, 4)  # the fixture's --max-poses is 1000
    problem(post(server, oid, errors_stream(*many)), 413)


def test_an_object_without_stored_vertices_is_409_until_uploaded_again(server: Server):
    v, f = shapes.prism(6)
    data = ply_bytes(v * 30, f)
    oid = httpx.post(server.url + "/v1/objects", content=data, headers={"content-type": "model/ply"},
                     timeout=60).json()["object_id"]
    with sqlite3.connect(server.cache_url.removeprefix("sqlite:///")) as db:  # as an older version left it
        db.execute("DELETE FROM reports WHERE id = ?", (points_key(oid),))
    re_, te_, rg, tg = estimates(4, 5)
    assert "upload the model again" in problem(post(server, oid, errors_stream(re_, te_, rg, tg)), 409)["detail"]
    again = httpx.post(server.url + "/v1/objects", content=data, headers={"content-type": "model/ply"}, timeout=60)
    assert again.status_code == 200 and again.json()["object_id"] == oid
    assert post(server, oid, errors_stream(re_, te_, rg, tg)).status_code == 200
