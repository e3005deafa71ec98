"""The per-object report cache, shared by the CLI, batch jobs and the service.

Two backends behind one interface, chosen by URL (:func:`open_cache`):

``sqlite:///path/to/file`` (or a plain path)
    A SQLite file in WAL mode: survives restarts, safe across processes on
    one machine. The default, under the user's cache folder
    (:func:`default_cache_url`).
``redis://host:port/db``
    Redis, shared by service replicas and batch jobs on other machines
    (needs the ``redis`` package).

Both hold complete reports only (written once, after a successful analysis)
and short-lived **claims**: the replica that computes an object claims it
with its owner identity and a short lifetime that it renews while it works
(a heartbeat), so every other replica waits for that report instead of
computing it again, and a replica that dies leaves a claim that expires in
seconds. Reports can be limited in total size and in age; the oldest go first.
"""

from __future__ import annotations

import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any, Protocol
from urllib.parse import urlparse

from .errors import OptionError


class CacheError(RuntimeError):
    """The cache cannot be reached or written (a server-side fault, not bad input)."""


class ReportCache(Protocol):
    """What every backend provides (all methods may raise :class:`CacheError`)."""

    def get(self, key: str) -> bytes | None: ...
    def has(self, key: str) -> bool: ...
    def put(self, key: str, value: bytes) -> None: ...
    def claim(self, key: str, owner: str, ttl_s: float) -> bool: ...
    def renew(self, key: str, owner: str, ttl_s: float) -> bool: ...
    def release(self, key: str, owner: str) -> None: ...
    def claimed(self, key: str) -> bool: ...
    def ping(self) -> bool: ...
    def writable(self) -> bool: ...
    def close(self) -> None: ...


class SQLiteCache:
    """A SQLite file in WAL mode (one connection per process, serialised by a lock)."""

    def __init__(self, path: str, max_bytes: int | None = None, max_age_s: float | None = None) -> None:
        self.path = path
        self.max_bytes, self.max_age_s = max_bytes, max_age_s
        self._lock = threading.Lock()
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(path, check_same_thread=False, timeout=30, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("CREATE TABLE IF NOT EXISTS reports (id TEXT PRIMARY KEY, body BLOB NOT NULL, "
                             "created REAL NOT NULL DEFAULT 0, size INTEGER NOT NULL DEFAULT 0)")
            columns = {row[1] for row in self._db.execute("PRAGMA table_info(reports)")}
            for column in ("created", "size"):  # files written by pimech 0.1 lack them
                if column not in columns:
                    kind = "REAL" if column == "created" else "INTEGER"
                    self._db.execute(f"ALTER TABLE reports ADD COLUMN {column} {kind} NOT NULL DEFAULT 0")
            self._db.execute("CREATE INDEX IF NOT EXISTS reports_created ON reports (created)")
            self._keep_total()
            self._db.execute("CREATE TABLE IF NOT EXISTS claims "
                             "(id TEXT PRIMARY KEY, owner TEXT NOT NULL, expires REAL NOT NULL)")
            self._db.execute("CREATE TABLE IF NOT EXISTS probe (id INTEGER PRIMARY KEY, at REAL)")
        except (sqlite3.Error, OSError) as exc:
            raise CacheError(f"cannot open the SQLite cache {path} ({exc})") from None

    def _keep_total(self) -> None:
        """The reports' total size in a row of its own, kept by triggers in every process that writes
        the file: eviction reads one row, not the size of every report (``put`` was O(n))."""
        self._db.execute("BEGIN IMMEDIATE")
        try:
            self._db.execute("CREATE TABLE IF NOT EXISTS totals (id INTEGER PRIMARY KEY CHECK (id = 1), "
                             "bytes INTEGER NOT NULL)")
            self._db.execute("INSERT OR IGNORE INTO totals (id, bytes) SELECT 1, COALESCE(SUM(size), 0) FROM reports")
            self._db.execute("CREATE TRIGGER IF NOT EXISTS reports_added AFTER INSERT ON reports "
                             "BEGIN UPDATE totals SET bytes = bytes + NEW.size WHERE id = 1; END")
            self._db.execute("CREATE TRIGGER IF NOT EXISTS reports_removed AFTER DELETE ON reports "
                             "BEGIN UPDATE totals SET bytes = bytes - OLD.size WHERE id = 1; END")
            self._db.execute("COMMIT")
        except BaseException:
            self._db.execute("ROLLBACK")
            raise

    def total_bytes(self) -> int:
        """The size of every report held, in bytes."""
        return int(self._run("SELECT bytes FROM totals WHERE id = 1").fetchone()[0])

    def _run(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Cursor:
        try:
            with self._lock:
                return self._db.execute(sql, args)
        except sqlite3.Error as exc:
            raise CacheError(f"SQLite cache {self.path}: {exc}") from None

    def get(self, key: str) -> bytes | None:
        row = self._run("SELECT body FROM reports WHERE id = ?", (key,)).fetchone()
        return None if row is None else bytes(row[0])

    def has(self, key: str) -> bool:
        """Whether ``key`` is held, without reading its value."""
        return self._run("SELECT 1 FROM reports WHERE id = ?", (key,)).fetchone() is not None

    def put(self, key: str, value: bytes) -> None:
        now = time.time()
        self._run("INSERT OR IGNORE INTO reports (id, body, created, size) VALUES (?, ?, ?, ?)",
                  (key, value, now, len(value)))
        self._evict(now)

    def _evict(self, now: float) -> None:
        if self.max_age_s is not None:
            self._run("DELETE FROM reports WHERE created < ?", (now - self.max_age_s,))
        if self.max_bytes is None:
            return
        total = self.total_bytes()
        while total > self.max_bytes:  # drop the oldest until the rest fits, a page of them at a time
            rows = self._run("SELECT id, size FROM reports ORDER BY created LIMIT 64").fetchall()
            if not rows:
                return
            drop = []
            for key, size in rows:
                if total <= self.max_bytes:
                    break
                drop.append((key,))
                total -= size
            with self._lock:
                self._db.executemany("DELETE FROM reports WHERE id = ?", drop)
            total = self.total_bytes()

    def claim(self, key: str, owner: str, ttl_s: float) -> bool:
        now = time.time()
        try:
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
        except sqlite3.Error as exc:
            raise CacheError(f"SQLite cache {self.path}: {exc}") from None
        return cur.rowcount == 1

    def renew(self, key: str, owner: str, ttl_s: float) -> bool:
        cur = self._run("UPDATE claims SET expires = ? WHERE id = ? AND owner = ?", (time.time() + ttl_s, key, owner))
        return cur.rowcount == 1

    def release(self, key: str, owner: str) -> None:
        self._run("DELETE FROM claims WHERE id = ? AND owner = ?", (key, owner))

    def claimed(self, key: str) -> bool:
        row = self._run("SELECT 1 FROM claims WHERE id = ? AND expires >= ?", (key, time.time())).fetchone()
        return row is not None

    def ping(self) -> bool:
        self._run("SELECT 1").fetchone()
        return True

    def writable(self) -> bool:
        self._run("INSERT OR REPLACE INTO probe (id, at) VALUES (1, ?)", (time.time(),))
        return True

    def close(self) -> None:
        with self._lock:
            self._db.close()


_RELEASE = "if redis.call('get', KEYS[1]) == ARGV[1] then return redis.call('del', KEYS[1]) end return 0"
_RENEW = ("if redis.call('get', KEYS[1]) == ARGV[1] then return redis.call('pexpire', KEYS[1], ARGV[2]) "
          "end return 0")


class RedisCache:
    """Redis, shared by replicas: reports under ``pimech:report:<id>`` (expiring
    after ``max_age_s`` when set; total size is Redis's own ``maxmemory``
    policy), claims ``SET NX PX`` under ``pimech:claim:<id>``, renewed and
    released only by their owner (Lua)."""

    def __init__(self, url: str, max_age_s: float | None = None, timeout_s: float = 5.0) -> None:
        try:
            import redis
        except ImportError:
            raise OptionError("cache", "a redis:// cache needs the redis package (pip install redis)") from None
        self._errors: tuple[type[BaseException], ...] = (redis.RedisError, OSError)
        self.url = url
        self.max_age_s = max_age_s
        self._redis = redis.Redis.from_url(url, socket_timeout=timeout_s, socket_connect_timeout=timeout_s)
        self._release = self._redis.register_script(_RELEASE)
        self._renew = self._redis.register_script(_RENEW)

    def _call(self, fn: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except self._errors as exc:
            raise CacheError(f"Redis cache {urlparse(self.url).netloc}: {exc}") from None

    def get(self, key: str) -> bytes | None:
        value = self._call(self._redis.get, f"pimech:report:{key}")
        return None if value is None else bytes(value)

    def has(self, key: str) -> bool:
        return bool(self._call(self._redis.exists, f"pimech:report:{key}"))

    def put(self, key: str, value: bytes) -> None:
        ex = None if self.max_age_s is None else max(1, int(self.max_age_s))
        self._call(self._redis.set, f"pimech:report:{key}", value, nx=True, ex=ex)

    def claim(self, key: str, owner: str, ttl_s: float) -> bool:
        return bool(self._call(self._redis.set, f"pimech:claim:{key}", owner, nx=True, px=int(ttl_s * 1000)))

    def renew(self, key: str, owner: str, ttl_s: float) -> bool:
        return bool(self._call(self._renew, keys=[f"pimech:claim:{key}"], args=[owner, int(ttl_s * 1000)]))

    def release(self, key: str, owner: str) -> None:
        self._call(self._release, keys=[f"pimech:claim:{key}"], args=[owner])

    def claimed(self, key: str) -> bool:
        return bool(self._call(self._redis.exists, f"pimech:claim:{key}"))

    def ping(self) -> bool:
        return bool(self._call(self._redis.ping))

    def writable(self) -> bool:
        return bool(self._call(self._redis.set, "pimech:probe", "1", px=5000))

    def close(self) -> None:
        self._redis.close()


def default_cache_url() -> str:
    """``sqlite:///`` a file under ``$XDG_CACHE_HOME/pimech`` (``~/.cache/pimech``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return f"sqlite:///{os.path.join(base, 'pimech', 'reports.sqlite3')}"


def open_cache(url: str, max_bytes: int | None = None, max_age_s: float | None = None) -> ReportCache:
    """A cache from ``sqlite:///path`` (or a plain path) or ``redis://…``."""
    parsed = urlparse(url)
    if parsed.scheme in ("redis", "rediss", "unix"):
        return RedisCache(url, max_age_s=max_age_s)
    if parsed.scheme == "sqlite":
        path = "/" + url[len("sqlite:////"):] if url.startswith("sqlite:////") else url[len("sqlite:///"):]
        if not path:
            raise OptionError("cache", f"{url!r} names no file: use sqlite:///path/to/file")
        return SQLiteCache(path, max_bytes=max_bytes, max_age_s=max_age_s)
    if parsed.scheme == "":
        return SQLiteCache(url, max_bytes=max_bytes, max_age_s=max_age_s)
    raise OptionError("cache", f"unsupported cache URL {url!r}: use sqlite:///path or redis://host:port/db")
