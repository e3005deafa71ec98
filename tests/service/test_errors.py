"""Every error status is problem+json, never a 500, and never writes the cache."""

from __future__ import annotations

import httpx
import numpy as np

from tests.support import shapes
from tests.support.servers import Server, ply_bytes, problem


def test_upload_errors(server: Server):
    url = server.url + "/v1/objects"
    before = server.cached_reports()
    problem(httpx.post(url, content=b"ply\nformat ascii 1.0\nend_header\n",
                       headers={"content-type": "model/ply"}), 422)
    problem(httpx.post(url, content=b"", headers={"content-type": "model/ply"}), 422)
    body = problem(httpx.post(url, content=b"x", headers={"content-type": "image/png"}), 415)
    assert "ply" in body["supported_formats"]
    problem(httpx.post(url, content=b"x", headers={"content-type": "application/octet-stream"}), 415)
    problem(httpx.post(url, content=b"{", headers={"content-type": "application/json"}), 400)
    problem(httpx.post(url, json={"points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}), 422)
    problem(httpx.post(url, json={"points": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}), 422)
    problem(httpx.post(url, json={"points": "many"}), 422)
    problem(httpx.post(url, json={"vertices": []}), 422)
    problem(httpx.post(url, files={"other": ("a.ply", b"x")}), 400)
    v, f = shapes.box()
    problem(httpx.post(url, content=ply_bytes(v, f[1:]), params={"inertia": "volume"},
                       headers={"content-type": "model/ply"}), 422)
    problem(httpx.post(url, content=ply_bytes(v, f), params={"inertia": "points"},
                       headers={"content-type": "model/ply"}), 422)
    problem(httpx.post(url, content=ply_bytes(v, f), params={"tolerance": "7"},
                       headers={"content-type": "model/ply"}), 422)
    assert server.cached_reports() == before  # no bad upload wrote the cache


def test_too_large_is_refused_while_streaming(server: Server):
    url = server.url + "/v1/objects"
    big = b"0" * (9 * 1024 * 1024)
    body = problem(httpx.post(url, content=big, headers={"content-type": "model/ply"}), 413)
    assert body["limit"] == 8 * 1024 * 1024

    def chunks():  # no Content-Length: refused once the running total passes the limit
        for _ in range(20):
            yield b"0" * (1024 * 1024)

    problem(httpx.post(url, content=chunks(), headers={"content-type": "model/ply"}), 413)


def test_routing_errors(server: Server):
    problem(httpx.get(server.url + "/v1/objects/" + "0" * 32), 404)
    problem(httpx.get(server.url + "/v1/objects/not-an-id"), 422)
    problem(httpx.get(server.url + "/nowhere"), 404)
    problem(httpx.delete(server.url + "/v1/objects"), 405)


def test_bad_input_leaves_cache_untouched(server: Server):
    before = server.cached_reports()
    for _ in range(3):
        r = httpx.post(server.url + "/v1/objects", content=b"solid x\nendsolid x\n",
                       headers={"content-type": "model/stl"})
        problem(r, 422)
    assert server.cached_reports() == before  # read from the cache file itself, not from a success counter


def test_queue_limit_gives_503_with_retry_after(tmp_path):
    srv = Server(f"sqlite:///{tmp_path / 'q.sqlite3'}", workers=1,
                 env={"PIMECH_MAX_QUEUE": "0"}).start()
    try:
        rng = np.random.default_rng(0)
        import concurrent.futures as cf

        def upload(seed):
            pts = np.random.default_rng(seed).normal(size=(400_000, 3)) * [1, 2, 3]
            from tests.support.servers import npy_bytes

            return httpx.post(srv.url + "/v1/objects", content=npy_bytes(pts),
                              headers={"content-type": "application/x-npy"}, timeout=120)

        del rng
        with cf.ThreadPoolExecutor(3) as pool:
            results = list(pool.map(upload, [1, 2, 3]))
        codes = sorted(r.status_code for r in results)
        assert 201 in codes and 503 in codes, codes
        busy = next(r for r in results if r.status_code == 503)
        assert busy.headers["retry-after"] == "5"
        assert busy.headers["content-type"] == "application/problem+json"
    finally:
        srv.stop()
