"""Real uvicorn servers (subprocesses) and request helpers for the end-to-end tests."""

from __future__ import annotations

import io
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
REDIS_URL = "redis://127.0.0.1:6379/15"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, cache: str, *extra: str, workers: int = 1, env: dict[str, str] | None = None):
        self.cache_url = cache
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.args = [sys.executable, "-m", "pimech.cli", "serve", "--port", str(self.port),
                     "--cache", cache, "--workers", str(workers), *extra]
        self.env = {**os.environ, **(env or {})}
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> Server:
        self.proc = subprocess.Popen(self.args, cwd=ROOT, env=self.env, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE)
        deadline = time.time() + 90
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.proc.stderr.read().decode()[-2000:]}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError("server did not become ready")

    def kill(self) -> None:
        """SIGKILL the server (its workers must die with it)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def cached_reports(self) -> int:
        """Reports in this server's SQLite cache file (read directly, not through the server)."""
        import sqlite3

        path = self.cache_url[len("sqlite:///"):]
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            return int(db.execute("SELECT COUNT(*) FROM reports").fetchone()[0])

    def metric(self, name: str) -> float:
        for line in httpx.get(self.url + "/metrics").text.splitlines():
            if line.startswith(name + " "):
                return float(line.split()[1])
        return 0.0




def ply_bytes(v, f) -> bytes:
    return trimesh.Trimesh(v, f, process=False).export(file_type="ply")


def pose_records(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    r = Rotation.random(n, random_state=rng).as_matrix()
    t = rng.normal(size=(n, 3)) * 100
    return [{"cam_R_m2c": r[i].reshape(9).tolist(), "cam_t_m2c": t[i].tolist(), "obj_id": 1}
            for i in range(n)], r, t


def npy_bytes(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(arr))
    return buf.getvalue()


def problem(r: httpx.Response, status: int) -> dict:
    """Assert ``r`` is an RFC 9457 problem with ``status``; return its body."""
    assert r.status_code == status, (r.status_code, r.text[:500])
    assert r.headers["content-type"] == "application/problem+json", r.headers["content-type"]
    body = r.json()
    assert body["status"] == status and body["title"] and body["detail"] and body["type"]
    return body


class HealthProbe:
    """Polls ``/healthz`` every 20 ms in a thread and records each latency;
    leaving the block fails if any answer was not 200."""

    def __init__(self, url: str) -> None:
        self.url, self.latencies, self.statuses = url + "/healthz", [], []
        self.answered: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client() as client:
            while not self._stop.is_set():
                start = time.perf_counter()
                self.statuses.append(client.get(self.url, timeout=60).status_code)
                self.latencies.append(time.perf_counter() - start)
                self.answered.append(time.perf_counter())
                self._stop.wait(0.02)

    def answered_during(self) -> int:
        """Answers that came back while the block ran (a stalled event loop gives one, late)."""
        start, end = self._window
        return sum(start < t < end for t in self.answered)

    def __enter__(self) -> HealthProbe:
        self._thread.start()
        self._window = [time.perf_counter(), float("inf")]
        return self

    def __exit__(self, *exc: object) -> None:
        self._window[1] = time.perf_counter()
        self._stop.set()
        self._thread.join()
        bad = [s for s in self.statuses if s != 200]
        assert not bad, f"/healthz answered {sorted(set(bad))}"

    def p95(self) -> float:
        return float(np.quantile(self.latencies, 0.95))

    def summary(self) -> str:
        """p50 / p95 / max in milliseconds."""
        ms = 1000 * np.asarray(self.latencies or [0.0])
        return f"{np.median(ms):6.1f} / {np.quantile(ms, 0.95):6.1f} / {ms.max():7.1f}"


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (read from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == pid:
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def rss(pid: int) -> int:
    """Resident bytes of ``pid`` and its children."""
    total = 0
    for p in [pid, *children(pid)]:
        try:
            for line in (Path("/proc") / str(p) / "status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) * 1024
        except OSError:
            pass
    return total


def wait_until(condition, limit_s: float = 60.0, what: str = "condition") -> None:
    """Poll ``condition`` until it holds; a generous bound, not a timing."""
    deadline = time.monotonic() + limit_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} did not hold within {limit_s:g} s"
        time.sleep(0.05)


def claims_held(cache_url: str) -> int:
    """How many analysis claims the cache at ``cache_url`` holds now (SQLite file or Redis)."""
    if cache_url.startswith("sqlite:///"):
        import sqlite3

        with sqlite3.connect(cache_url[len("sqlite:///"):]) as db:
            try:
                return int(db.execute("SELECT count(*) FROM claims WHERE expires >= ?", (time.time(),)).fetchone()[0])
            except sqlite3.OperationalError:  # not created yet
                return 0
    import redis

    client = redis.Redis.from_url(cache_url)
    try:
        return sum(1 for _ in client.scan_iter("pimech:claim:*"))
    finally:
        client.close()
