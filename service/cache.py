"""The per-object report cache: SQLite (default, a file) or Redis (shared).

Both hold complete reports only (written once, after a successful analysis)
and short-lived *claims*, so that replicas sharing a cache compute each
object once; a claim expires, so a crashed replica cannot block an object.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path
from typing import Protocol
from urllib.parse import urlparse


class Cache(Protocol):
    def get(self, key: str) -> bytes | None: ...
    def put(self, key: str, value: bytes) -> None: ...
    def claim(self, key: str, owner: str, ttl_s: float) -> bool: ...
    def release(self, key: str, owner: str) -> None: ...
    def claimed(self, key: str) -> bool: ...
    def ping(self) -> bool: ...
    def close(self) -> None: ...


class SQLiteCache:
    """A SQLite file in WAL mode: survives restarts, safe across processes."""

    def __init__(self, path: str) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(path, check_same_thread=False, timeout=30, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute("CREATE TABLE IF NOT EXISTS reports (id TEXT PRIMARY KEY, body BLOB NOT NULL)")
        self._db.execute("CREATE TABLE IF NOT EXISTS claims "
                         "(id TEXT PRIMARY KEY, owner TEXT NOT NULL, expires REAL NOT NULL)")

    def get(self, key: str) -> bytes | None:
        with self._lock:
            row = self._db.execute("SELECT body FROM reports WHERE id = ?", (key,)).fetchone()
        return None if row is None else bytes(row[0])

    def put(self, key: str, value: bytes) -> None:
        with self._lock:
            self._db.execute("INSERT OR IGNORE INTO reports (id, body) VALUES (?, ?)", (key, value))

    def claim(self, key: str, owner: str, ttl_s: float) -> bool:
        now = time.time()
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute("DELETE FROM claims WHERE id = ? AND expires < ?", (key, now))
                cur = self._db.execute("INSERT OR IGNORE INTO claims (id, owner, expires) VALUES (?, ?, ?)",
                                       (key, owner, now + ttl_s))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return cur.rowcount == 1

    def release(self, key: str, owner: str) -> None:
        with self._lock:
            self._db.execute("DELETE FROM claims WHERE id = ? AND owner = ?", (key, owner))

    def claimed(self, key: str) -> bool:
        with self._lock:
            row = self._db.execute("SELECT 1 FROM claims WHERE id = ? AND expires >= ?",
                                   (key, time.time())).fetchone()
        return row is not None

    def ping(self) -> bool:
        with self._lock:
            self._db.execute("SELECT 1").fetchone()
        return True

    def close(self) -> None:
        with self._lock:
            self._db.close()


_RELEASE = "if redis.call('get', KEYS[1]) == ARGV[1] then return redis.call('del', KEYS[1]) end return 0"


class RedisCache:
    """Redis, shared by replicas: reports under ``pimech:report:<id>``, claims
    ``SET NX PX`` under ``pimech:claim:<id>``, released only by their owner."""

    def __init__(self, url: str) -> None:
        import redis

        self._redis = redis.Redis.from_url(url, socket_timeout=5, socket_connect_timeout=5)
        self._release = self._redis.register_script(_RELEASE)

    def get(self, key: str) -> bytes | None:
        value = self._redis.get(f"pimech:report:{key}")
        return None if value is None else bytes(value)  # type: ignore[arg-type]

    def put(self, key: str, value: bytes) -> None:
        self._redis.set(f"pimech:report:{key}", value, nx=True)

    def claim(self, key: str, owner: str, ttl_s: float) -> bool:
        return bool(self._redis.set(f"pimech:claim:{key}", owner, nx=True, px=int(ttl_s * 1000)))

    def release(self, key: str, owner: str) -> None:
        self._release(keys=[f"pimech:claim:{key}"], args=[owner])

    def claimed(self, key: str) -> bool:
        return bool(self._redis.exists(f"pimech:claim:{key}"))

    def ping(self) -> bool:
        return bool(self._redis.ping())

    def close(self) -> None:
        self._redis.close()


def open_cache(url: str) -> Cache:
    """A cache from ``sqlite:///path`` (or a plain path) or ``redis://…``."""
    parsed = urlparse(url)
    if parsed.scheme in ("redis", "rediss", "unix"):
        return RedisCache(url)
    if parsed.scheme == "sqlite":
        path = url[len("sqlite:///"):] if url.startswith("sqlite:///") else parsed.path
        if url.startswith("sqlite:////"):
            path = "/" + url[len("sqlite:////"):]
        return SQLiteCache(path)
    if parsed.scheme == "":
        return SQLiteCache(url)
    raise ValueError(f"unsupported cache URL {url!r}: use sqlite:///path or redis://host:port/db")
