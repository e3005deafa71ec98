"""The report cache, both backends: a real SQLite file and the real Redis (db 15)."""

from __future__ import annotations

import sqlite3
import time

import pytest

from pimech.cache import CacheError, SQLiteCache, open_cache
from tests.support.servers import REDIS_URL, wait_until


@pytest.fixture(params=["sqlite", "redis"])
def cache(request, tmp_path):
    if request.param == "sqlite":
        c = open_cache(f"sqlite:///{tmp_path / 'c.sqlite3'}")
    else:
        import redis

        try:
            redis.Redis.from_url(REDIS_URL).flushdb()
        except redis.ConnectionError:
            pytest.fail("Redis must run on 127.0.0.1:6379 (scripts/test.sh starts one)")
        c = open_cache(REDIS_URL)
    yield c
    c.close()


def test_claims_are_owned_renewed_and_expire(cache):
    assert cache.claim("k1", "me", 5.0) and not cache.claim("k1", "you", 5.0)
    cache.release("k1", "you")  # not the owner: no effect
    assert cache.claimed("k1")
    assert not cache.renew("k1", "you", 5.0) and cache.renew("k1", "me", 5.0)
    cache.release("k1", "me")
    assert not cache.claimed("k1")
    assert cache.claim("k2", "me", 0.2)
    assert cache.renew("k2", "me", 0.2)  # a heartbeat keeps it ...
    wait_until(lambda: not cache.claimed("k2"), limit_s=30, what="the claim expired")  # ... until it stops
    assert cache.claim("k2", "you", 5.0)  # (a crashed replica): then the object is free


def test_reports_are_written_once(cache):
    cache.put("r", b"report")
    cache.put("r", b"other")
    assert cache.get("r") == b"report" and cache.get("missing") is None
    assert cache.has("r") and not cache.has("missing")
    assert cache.ping() and cache.writable()


def test_sqlite_size_and_age_limits(tmp_path):
    small = SQLiteCache(str(tmp_path / "s.sqlite3"), max_bytes=2500)
    for i in range(5):
        small.put(f"k{i}", bytes(1000))
        time.sleep(0.01)
    kept = [k for k in (f"k{i}" for i in range(5)) if small.get(k) is not None]
    assert kept == ["k3", "k4"]  # the oldest went first
    # Ages are the file's own: a report written two minutes ago (its row says so) is past a
    # minute's age and goes at the next write, one written now stays, whatever the clock's speed.
    path = tmp_path / "a.sqlite3"
    aged = SQLiteCache(str(path), max_age_s=60.0)
    aged.put("old", b"x")
    aged.put("fresh", b"z")
    with sqlite3.connect(path) as db:
        db.execute("UPDATE reports SET created = created - 120 WHERE id = 'old'")
    assert aged.get("old") == b"x"  # reads never drop anything
    aged.put("new", b"y")
    assert aged.get("old") is None and aged.get("fresh") == b"z" and aged.get("new") == b"y"


def test_sqlite_keeps_the_total_size_of_its_reports_for_every_writer(tmp_path):
    # Two processes' caches on one file (two connections): each write and eviction of either is in
    # the total both read, which is what eviction compares with its limit.
    path = str(tmp_path / "t.sqlite3")
    one, two = SQLiteCache(path, max_bytes=10_000), SQLiteCache(path, max_bytes=10_000)
    sizes = [700, 1300, 2100, 3400, 4100, 900]
    for i, size in enumerate(sizes):
        (one if i % 2 else two).put(f"k{i}", bytes(size))
        time.sleep(0.01)
        with sqlite3.connect(path) as db:
            held = db.execute("SELECT COALESCE(SUM(size), 0) FROM reports").fetchone()[0]
        assert one.total_bytes() == two.total_bytes() == held <= 10_000
    assert one.get("k0") is None and one.get("k5") is not None  # the oldest went first
    one.put("k0", bytes(5))  # a key written again is not counted again
    one.put("k0", bytes(5))
    with sqlite3.connect(path) as db:
        assert one.total_bytes() == db.execute("SELECT SUM(size) FROM reports").fetchone()[0]


def test_sqlite_file_of_an_older_version_is_migrated(tmp_path):
    path = tmp_path / "old.sqlite3"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE reports (id TEXT PRIMARY KEY, body BLOB NOT NULL)")
    db.execute("INSERT INTO reports VALUES ('a', x'01')")
    db.commit()
    db.close()
    cache = SQLiteCache(str(path), max_bytes=10)
    assert cache.total_bytes() == 0  # the old rows' sizes are unknown (0), as the eviction counted them
    cache.put("b", b"23")
    assert cache.get("a") == b"\x01" and cache.get("b") == b"23" and cache.total_bytes() == 2


def test_unusable_caches_are_clear_errors(tmp_path):
    from pimech.errors import OptionError

    with pytest.raises(OptionError, match="unsupported cache URL"):
        open_cache("ftp://x")
    (tmp_path / "ro").mkdir()
    blocker = tmp_path / "ro" / "file"
    blocker.write_text("")
    with pytest.raises(CacheError, match="cannot open"):
        open_cache(f"sqlite:///{blocker}/c.sqlite3")
    unreachable = open_cache("redis://127.0.0.1:1/0")
    with pytest.raises(CacheError, match="Redis cache"):
        unreachable.ping()
