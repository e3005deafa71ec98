"""Two server processes sharing a real Redis on 127.0.0.1:6379."""

from __future__ import annotations

import concurrent.futures as cf
import time

import httpx
import pytest

from pimech.hashing import object_id
from pimech.io import load_bytes
from pimech.options import AnalysisOptions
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


def set_calls(redis) -> int:
    return int(redis.info("commandstats").get("cmdstat_set", {}).get("calls", 0))


def test_concurrent_identical_uploads_are_computed_once(replicas, redis_available):
    a, b = replicas
    before = a.metric("pimech_analyses_total") + b.metric("pimech_analyses_total")
    v, f = shapes.cylinder(0.5, 2.0, sections=64)
    data = ply_bytes(v, f)
    geometry = load_bytes(data, "ply")
    oid = object_id(geometry, AnalysisOptions().resolved(geometry).key())
    # Hold the object's claim as a third replica would while it computes: every
    # upload below is in flight at once, whatever the machine's speed.
    claim = f"pimech:claim:{oid}"
    assert redis_available.set(claim, "held-by-the-test", nx=True, px=120_000)
    baseline = set_calls(redis_available)

    def post(server):
        return httpx.post(server.url + "/v1/objects", content=data,
                          headers={"content-type": "model/ply"}, timeout=120)

    with cf.ThreadPoolExecutor(6) as pool:
        futures = [pool.submit(post, s) for s in [a, b, a, b, a, b]]
        deadline = time.monotonic() + 60
        while set_calls(redis_available) < baseline + 2:  # both replicas tried to claim it, and wait
            assert time.monotonic() < deadline, "the replicas never tried to claim the object"
            assert not any(fut.done() for fut in futures), [fut.result().status_code for fut in futures if fut.done()]
            time.sleep(0.02)
        assert not any(fut.done() for fut in futures)  # nobody computes while the claim is held
        redis_available.delete(claim)
        results = [fut.result() for fut in futures]
    codes = [r.status_code for r in results]
    assert codes.count(201) == 1 and codes.count(200) == 5, codes
    assert len({r.content for r in results}) == 1
    assert results[0].json()["object_id"] == oid
    after = a.metric("pimech_analyses_total") + b.metric("pimech_analyses_total")
    assert after == before + 1
