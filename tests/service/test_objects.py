"""Uploads in every form, the cache, ETags and persistence, through a real server."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest
import trimesh

from tests.support import shapes
from tests.support.formats import textured_glb
from tests.support.servers import Server, npy_bytes, ply_bytes

FORMS = ["ply", "obj", "stl", "glb", "off", "multipart", "json_points", "npy"]


def upload_forms(tmp_path, form):
    """One upload per form, each of a geometry of its own (equal geometry is one object)."""
    scale = 1.0 + FORMS.index(form)
    v, f = shapes.prism(5)
    v = v * scale
    mesh = trimesh.Trimesh(v, f, process=False)
    pts = shapes.asymmetric()[0] * scale
    builders = {
        "ply": lambda: dict(content=ply_bytes(v, f), headers={"content-type": "model/ply"}),
        "obj": lambda: dict(content=mesh.export(file_type="obj").encode(), headers={"content-type": "model/obj"}),
        "stl": lambda: dict(content=mesh.export(file_type="stl"), headers={"content-type": "model/stl"}),
        "glb": lambda: dict(content=textured_glb(v, f, tmp_path / "m.glb").read_bytes(),
                            headers={"content-type": "model/gltf-binary"}, params={"convention": "geometry"}),
        "off": lambda: dict(content=mesh.export(file_type="off").encode(),
                            headers={"content-type": "application/octet-stream"}, params={"format": "off"}),
        "multipart": lambda: dict(files={"file": ("obj_000001.ply", ply_bytes(v, f), "application/octet-stream")}),
        "json_points": lambda: dict(json={"points": pts.tolist()}),
        "npy": lambda: dict(content=npy_bytes(pts), headers={"content-type": "application/x-npy"}),
    }
    return builders[form]()


@pytest.mark.parametrize("form", FORMS)
def test_upload_then_cache_hit(server: Server, tmp_path, form):
    kwargs = upload_forms(tmp_path, form)
    first = httpx.post(server.url + "/v1/objects", timeout=60, **kwargs)
    assert first.status_code == 201, first.text
    report = first.json()
    assert first.headers["location"] == f"/v1/objects/{report['object_id']}"
    assert report["symmetry"]["group"] == ("C1" if form in ("json_points", "npy") else "D5")
    again = httpx.post(server.url + "/v1/objects", timeout=60, **kwargs)
    assert again.status_code == 200 and again.json() == report


def test_first_upload_is_201_and_counted(server: Server):
    v, f = shapes.box(1, 2, 3.5)
    before = server.metric("pimech_analyses_total")
    hits = server.metric("pimech_cache_hits_total")
    r1 = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f),
                    headers={"content-type": "model/ply"}, timeout=60)
    r2 = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f),
                    headers={"content-type": "model/ply"}, timeout=60)
    assert (r1.status_code, r2.status_code) == (201, 200)
    assert server.metric("pimech_analyses_total") == before + 1
    assert server.metric("pimech_cache_hits_total") == hits + 1
    assert "pimech_request_seconds_bucket" in httpx.get(server.url + "/metrics").text


def test_options_are_part_of_the_id(server: Server):
    v, f = shapes.box(1, 2, 4)
    body = dict(content=ply_bytes(v, f), headers={"content-type": "model/ply"}, timeout=60)
    a = httpx.post(server.url + "/v1/objects", **body).json()
    b = httpx.post(server.url + "/v1/objects", params={"inertia": "volume"}, **body).json()
    assert a["object_id"] != b["object_id"] and b["inertia"] == "volume"


def test_get_etag_304_immutable(server: Server):
    v, f = shapes.cyclic(7)
    oid = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f),
                     headers={"content-type": "model/ply"}, timeout=60).json()["object_id"]
    r = httpx.get(f"{server.url}/v1/objects/{oid}")
    assert r.status_code == 200 and r.json()["symmetry"]["group"] == "C7"
    assert r.headers["etag"] == f'"{oid}"' and "immutable" in r.headers["cache-control"]
    again = httpx.get(f"{server.url}/v1/objects/{oid}", headers={"if-none-match": r.headers["etag"]})
    assert again.status_code == 304 and again.content == b""


def test_health(server: Server):
    assert httpx.get(server.url + "/healthz").json() == {"status": "ok"}
    assert httpx.get(server.url + "/readyz").status_code == 200


def test_persistence_across_restart(tmp_path):
    cache = f"sqlite:///{tmp_path / 'persist.sqlite3'}"
    v, f = shapes.pyramid(9)
    body = dict(content=ply_bytes(v, f), headers={"content-type": "model/ply"}, timeout=60)
    first = Server(cache).start()
    try:
        created = httpx.post(first.url + "/v1/objects", **body)
        assert created.status_code == 201
    finally:
        first.stop()
    second = Server(cache).start()
    try:
        oid = created.json()["object_id"]
        assert httpx.get(f"{second.url}/v1/objects/{oid}").json() == created.json()
        assert httpx.post(second.url + "/v1/objects", **body).status_code == 200
        assert second.metric("pimech_analyses_total") == 0
    finally:
        second.stop()


def test_report_matches_library(server: Server):
    import pimech

    v, f = shapes.prism(8)
    got = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f),
                     headers={"content-type": "model/ply"}, timeout=60).json()
    want = pimech.analyze(ply_bytes(v, f), format="ply", name="<upload>").to_dict()
    assert got["object_id"] == want["object_id"]
    np.testing.assert_allclose(got["rotation"], want["rotation"], atol=1e-12)
    assert json.dumps(got["bop"], sort_keys=True) == json.dumps(want["bop"], sort_keys=True)
