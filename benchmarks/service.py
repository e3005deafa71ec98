"""HTTP figures on this machine, against a real `pimech serve` (SQLite cache):

* cached ``GET /v1/objects/{id}``: requests/s and p50/p99 latency next to
  ``GET /healthz`` (a bare FastAPI endpoint on the same server: the
  framework's floor), measured with wrk (Debian package ``wrk``) when present,
  else with a Python keep-alive client;
* canonicalising 100k poses over HTTP as JSON, NPY and Arrow (client-side
  time, serialisation included).

    python -m benchmarks.service [--seconds 10] [--connections 16]

(Run as a module from the repository root: it reuses the test suite's shapes.)
"""

from __future__ import annotations

import argparse
import io
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.canonicalize import best_of

ROOT = Path(__file__).resolve().parent.parent


def start_server(port: int, cache: str) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen([sys.executable, "-m", "pimech.cli", "serve", "--port", str(port), "--cache",
                             cache, "--workers", "1"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    for _ in range(300):
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise RuntimeError("server did not start")


def wrk(url: str, seconds: int, connections: int) -> tuple[float, float, float]:
    out = subprocess.run(["wrk", "-t2", f"-c{connections}", f"-d{seconds}s", "--latency", url],
                         capture_output=True, text=True, check=True).stdout

    def ms(label: str) -> float:
        m = re.search(rf"{label}%\s+([\d.]+)(us|ms|s)", out)
        assert m, out
        return float(m.group(1)) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[m.group(2)]

    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))  # type: ignore[union-attr]
    return rps, ms("50"), ms("99")


def python_load(url: str, seconds: int) -> tuple[float, float, float]:
    lat = []
    with httpx.Client() as client:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            t = time.perf_counter()
            client.get(url)
            lat.append(time.perf_counter() - t)
    lat.sort()
    return len(lat) / seconds, statistics.median(lat) * 1e3, lat[int(0.99 * len(lat))] * 1e3


def pose_batches(url: str, n: int, repeats: int = 3) -> tuple[float, float, float]:
    """Best-of client-side seconds to canonicalise ``n`` poses as JSON, NPY and Arrow."""
    import orjson
    import pyarrow as pa

    r = Rotation.random(n, random_state=np.random.default_rng(0)).as_matrix()
    t = np.random.default_rng(1).normal(size=(n, 3)) * 100
    records = [{"cam_R_m2c": a.tolist(), "cam_t_m2c": b.tolist()} for a, b in zip(r.reshape(n, 9), t, strict=True)]
    buf = io.BytesIO()
    np.save(buf, np.column_stack([r.reshape(n, 9), t]))
    npy = buf.getvalue()
    table = pa.table({"cam_R_m2c": pa.FixedSizeListArray.from_arrays(pa.array(r.reshape(-1)), 9),
                      "cam_t_m2c": pa.FixedSizeListArray.from_arrays(pa.array(t.reshape(-1)), 3)})

    with httpx.Client(timeout=300) as client:
        def as_json() -> None:
            resp = client.post(url, content=orjson.dumps({"poses": records}),
                               headers={"content-type": "application/json"})
            orjson.loads(resp.content)

        def as_npy() -> None:
            resp = client.post(url, content=npy, headers={"content-type": "application/x-npy"})
            np.load(io.BytesIO(resp.content))

        def as_arrow() -> None:
            sink = pa.BufferOutputStream()
            with pa.ipc.new_stream(sink, table.schema) as writer:
                writer.write_table(table)
            resp = client.post(url, content=bytes(sink.getvalue()),
                               headers={"content-type": "application/vnd.apache.arrow.stream"})
            pa.ipc.open_stream(resp.content).read_all()

        return best_of(as_json, repeats), best_of(as_npy, repeats), best_of(as_arrow, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=10)
    parser.add_argument("--connections", type=int, default=16)
    parser.add_argument("--port", type=int, default=8765)
    args = parser.parse_args()
    import trimesh

    from tests.support import shapes

    tmp = tempfile.mkdtemp()
    proc = start_server(args.port, f"sqlite:///{tmp}/bench.sqlite3")
    base = f"http://127.0.0.1:{args.port}"
    try:
        v, f = shapes.prism(6)
        data = trimesh.Trimesh(v * 30, f, process=False).export(file_type="ply")
        oid = httpx.post(base + "/v1/objects", content=data, headers={"content-type": "model/ply"},
                         timeout=120).json()["object_id"]
        load = (lambda u: wrk(u, args.seconds, args.connections)) if shutil.which("wrk") else (
            lambda u: python_load(u, args.seconds))
        tool = "wrk" if shutil.which("wrk") else "python client"
        bare = load(base + "/healthz")
        cached = load(f"{base}/v1/objects/{oid}")
        print(f"load generator: {tool}, {args.connections} connections, {args.seconds} s, same 2-core host")
        print(f"{'endpoint':<28}{'req/s':>10}{'p50 ms':>9}{'p99 ms':>9}")
        print(f"{'GET /healthz (floor)':<28}{bare[0]:>10.0f}{bare[1]:>9.2f}{bare[2]:>9.2f}")
        print(f"{'GET /v1/objects/{id}':<28}{cached[0]:>10.0f}{cached[1]:>9.2f}{cached[2]:>9.2f}")
        print(f"cached GET / floor: throughput {bare[0] / cached[0]:.2f}x, p50 {cached[1] / bare[1]:.2f}x")

        json_s, npy_s, arrow_s = pose_batches(f"{base}/v1/objects/{oid}/poses/canonicalize", 100_000)
        print(f"canonicalize 100000 poses over HTTP: JSON {json_s:.3f} s, NPY {npy_s:.3f} s, Arrow {arrow_s:.3f} s")
    finally:
        proc.terminate()
        proc.wait()


if __name__ == "__main__":
    main()
