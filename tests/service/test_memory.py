"""The workers' memory ceiling and admission at the service: a model past the ceiling is a 413 that
names it, its worker is replaced and the next upload is served; header bombs are refused at once.

Sizes come from the memory model (docs/conventions.md §11): a 4M-triangle model needs some 1.7 GB,
far past a 600 MB ceiling; a box needs nothing beyond a warmed worker's ~360 MB.
"""

from __future__ import annotations

import concurrent.futures

import httpx
import pytest

from tests.support import shapes
from tests.support.bombs import BOMBS
from tests.support.servers import Server, claims_held, problem, rss

pytestmark = pytest.mark.timeout(300)

CEILING_MB = 600


@pytest.fixture(scope="module")
def ceiling_server(tmp_path_factory):
    cache = tmp_path_factory.mktemp("ceiling") / "cache.sqlite3"
    srv = Server(f"sqlite:///{cache}", "--worker-memory-mb", str(CEILING_MB), workers=2).start()
    yield srv
    srv.stop()


def _upload(srv: Server, data: bytes, fmt: str) -> httpx.Response:
    return httpx.post(srv.url + "/v1/objects", content=data, params={"format": fmt},
                      headers={"content-type": "application/octet-stream"}, timeout=120)


def test_a_model_past_the_ceiling_is_413_naming_it_and_the_next_upload_is_served(ceiling_server: Server):
    big = shapes.binary_ply(*shapes.bumpy_torus(4_000_000))
    for _ in range(2):  # the replaced worker, and the one beside it, meet it alike
        p = problem(_upload(ceiling_server, big, "ply"), 413)
        assert p["limit"] == CEILING_MB and f"ceiling of {CEILING_MB} MB" in p["detail"]
        assert "worker_memory_mb" in p["detail"] and "replaced" in p["detail"]
    assert ceiling_server.cached_reports() == 0 and claims_held(ceiling_server.cache_url) == 0
    ok = _upload(ceiling_server, shapes.binary_ply(*shapes.box()), "ply")
    assert ok.status_code == 201 and ok.json()["symmetry"]["group"] == "D2"


def test_bombs_at_once_beside_a_normal_upload_are_refused_and_the_upload_is_served(ceiling_server: Server):
    bombs = ["bufferless.glb", "bufferless_1e12.glb", "sparse_base.glb", "instances.glb"]
    box = shapes.binary_ply(*shapes.cube(1.3))
    with concurrent.futures.ThreadPoolExecutor(5) as pool:
        refused = [pool.submit(_upload, ceiling_server, BOMBS[b][1], "glb") for b in bombs]
        normal = pool.submit(_upload, ceiling_server, box, "ply")
        for name, answer in zip(bombs, refused, strict=True):
            assert problem(answer.result(), 422)["detail"].startswith("<upload>: "), name
        assert normal.result().status_code == 201
    # Every worker held to its ceiling, and the main process to its own bodies: the tree stays within
    # what the settings promise (2 workers + 1 pose process at 600 MB, the main process's 1 GiB + bodies).
    assert rss(ceiling_server.proc.pid) < (3 * CEILING_MB + 1024 + 512) * 2**20
