"""Two server processes sharing a real Redis on 127.0.0.1:6379."""

from __future__ import annotations

import concurrent.futures as cf

import httpx
import pytest

from tests.support import shapes
from tests.support.servers import REDIS_URL, Server, ply_bytes


@pytest.fixture(scope="module")
def replicas(redis_available):
    redis_available.flushdb()
    a, b = Server(REDIS_URL), Server(REDIS_URL)
    with cf.ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda s: s.start(), [a, b]))
    yield a, b
    a.stop()
    b.stop()
    redis_available.flushdb()


def test_one_computes_the_other_serves(replicas):
    a, b = replicas
    v, f = shapes.prism(7)
    body = dict(content=ply_bytes(v, f), headers={"content-type": "model/ply"}, timeout=60)
    created = httpx.post(a.url + "/v1/objects", **body)
    assert created.status_code == 201
    oid = created.json()["object_id"]
    assert httpx.get(f"{b.url}/v1/objects/{oid}").json() == created.json()
    assert httpx.post(b.url + "/v1/objects", **body).status_code == 200


def test_concurrent_identical_uploads_are_computed_once(replicas):
    a, b = replicas
    before = a.metric("pimech_analyses_total") + b.metric("pimech_analyses_total")
    v, f = shapes.cylinder(0.5, 2.0, sections=512)  # big enough to overlap in time
    data = ply_bytes(v, f)

    def post(server):
        return httpx.post(server.url + "/v1/objects", content=data,
                          headers={"content-type": "model/ply"}, timeout=120)

    with cf.ThreadPoolExecutor(6) as pool:
        results = list(pool.map(post, [a, b, a, b, a, b]))
    codes = [r.status_code for r in results]
    assert codes.count(201) == 1 and codes.count(200) == 5, codes
    assert len({r.content for r in results}) == 1
    after = a.metric("pimech_analyses_total") + b.metric("pimech_analyses_total")
    assert after == before + 1
