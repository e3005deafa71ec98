"""Fixtures: a shared real server (SQLite cache) and the real Redis (db 15)."""

from __future__ import annotations

import pytest

from tests.support.servers import REDIS_URL, Server


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache") / "cache.sqlite3"
    srv = Server(f"sqlite:///{cache}", "--max-upload-mb", "8", "--max-poses", "1000").start()
    yield srv
    srv.stop()


@pytest.fixture(scope="session")
def redis_available():
    import redis

    client = redis.Redis.from_url(REDIS_URL)
    try:
        client.ping()
    except redis.ConnectionError:
        pytest.fail("Redis must run on 127.0.0.1:6379 (scripts/test.sh starts one)")
    return client
