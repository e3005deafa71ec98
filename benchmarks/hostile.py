"""Worst cases of hostile input against a real `pimech serve` (SQLite cache):
for each attack, the answer, how long it took, and the latency of ``/healthz``
polled meanwhile (p50 / p95 / max), so a stalled event loop shows.

    python -m benchmarks.hostile [--poses 1000000]

(Run as a module from the repository root: it reuses the test suite's server
and file helpers.)
"""

from __future__ import annotations

import argparse
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import numpy as np
import orjson
from scipy.spatial.transform import Rotation

from tests.support import shapes
from tests.support.formats import glb
from tests.support.servers import HealthProbe, Server, alive, children, npy_bytes, ply_bytes, rss


def attack(name: str, server: Server, send: Callable[[httpx.Client], httpx.Response | int]) -> None:
    assert server.proc is not None
    before = rss(server.proc.pid)
    with HealthProbe(server.url) as probe, httpx.Client(timeout=600) as client:
        start = time.perf_counter()
        response = send(client)
        seconds = time.perf_counter() - start
        grown = (rss(server.proc.pid) - before) / 2**20
    status = response if isinstance(response, int) else response.status_code
    print(f"{name:<44} {status:>4} {seconds:8.2f} s   {probe.summary()}   {grown:+7.0f} MB", flush=True)


def _arrow_bomb() -> bytes:
    """1 GB of zeros in 16 zstd batches beside one pose each: about 100 KB sent."""
    import pyarrow as pa

    rot = pa.FixedSizeListArray.from_arrays(pa.array(np.eye(3).reshape(9)), 9)
    tra = pa.FixedSizeListArray.from_arrays(pa.array([0.0, 0.0, 1.0]), 3)
    batch = pa.RecordBatch.from_arrays([rot, tra, pa.array([b"\0" * (64 << 20)], pa.binary())],
                                       names=["cam_R_m2c", "cam_t_m2c", "padding"])
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, batch.schema, options=pa.ipc.IpcWriteOptions(compression="zstd")) as writer:
        for _ in range(16):
            writer.write_batch(batch)
    return bytes(sink.getvalue().to_pybytes())


def _idle_bodies(server: Server, count: int, sent_mb: int) -> int:
    """``count`` uploads declaring 250 MB that send ``sent_mb`` MB, then wait (0) or leave (sent_mb > 0)."""
    sockets = []
    for _ in range(count):
        s = socket.create_connection(("127.0.0.1", server.port))
        s.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                  b"Content-Length: 262144000\r\n\r\n" + b"\0" * (sent_mb << 20))
        sockets.append(s)
    httpx.get(server.url + "/healthz")
    for s in sockets:
        s.close()
    deadline = time.monotonic() + 60
    while server.metric("pimech_request_body_bytes") > 0 and time.monotonic() < deadline:
        time.sleep(0.05)  # until the server has seen every client leave
    return 0


def round_two(server: Server, oid: str) -> None:
    """The attacks of the second hostile-input round."""
    bomb = _arrow_bomb()
    url = f"{server.url}/v1/objects/{oid}/poses/to-principal"
    attack(f"Arrow zstd bomb: 1 GB decoded, {len(bomb) >> 10} KB sent", server,
           lambda c: c.post(url, content=bomb, headers={"content-type": "application/vnd.apache.arrow.stream"}))
    attack("8 sockets: headers of 250 MB bodies, no body", server, lambda c: _idle_bodies(server, 8, 0))
    attack("12 uploads of 250 MB that leave after 20 MB", server, lambda c: _idle_bodies(server, 12, 20))
    v, f = shapes.prism(6)
    half_turn = [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    for count in (1000, 1_000_000):
        part = orjson.dumps({"symmetries_discrete": [half_turn] * count})
        attack(f"symmetries part: {count} half-turns ({len(part) >> 10} KB)", server,
               lambda c, part=part: c.post(server.url + "/v1/objects",
                                            files={"file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, part)}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=1_000_000)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    server = Server(f"sqlite:///{tmp / 'cache.sqlite3'}", "--max-poses", str(args.poses),
                    "--max-upload-mb", "400", env={"PIMECH_ANALYSIS_TIMEOUT_S": "60"}).start()
    print(f"{'attack':<44} {'HTTP':>4} {'answered':>10}   /healthz ms p50 / p95 / max   server RSS")
    try:
        def upload(body: bytes, media: str, **params: float) -> Callable[[httpx.Client], httpx.Response]:
            return lambda c: c.post(server.url + "/v1/objects", content=body, params=params,
                                    headers={"content-type": media})

        for repeats in (25_000, 250_000):
            body = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n" + b"f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n" * repeats
            attack(f"tetrahedron, {4 * repeats} repeated faces ({len(body) >> 20} MB)", server,
                   upload(body, "model/obj"))
        v, f = shapes.tetrahedron()
        attack("angle_step_deg=0.1 on a tetrahedron", server, upload(ply_bytes(v, f), "model/ply", angle_step_deg=0.1))
        for depth in (250, 1000):
            chain = [{"children": [i + 1], "mesh": 0, "translation": [2.0, 0, 0]} for i in range(depth)] + [{"mesh": 0}]
            attack(f"glTF chain of {depth} nested nodes", server, upload(glb(chain), "model/gltf-binary"))
        cycle = glb([{"children": [1], "mesh": 0}, {"children": [0], "mesh": 0}])
        attack("glTF node cycle", server, upload(cycle, "model/gltf-binary"))
        attack("JSON nested 100000 levels", server, upload(b"[" * 100_000 + b"]" * 100_000, "application/json"))
        cloud = npy_bytes(np.random.default_rng(1).normal(size=(1_000_000, 3)) * [1, 2, 3])
        attack("10^6-point cloud (NPY, 24 MB)", server, upload(cloud, "application/x-npy"))

        v, f = shapes.prism(6)
        oid = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                         timeout=60).json()["object_id"]
        n = args.poses
        rot = Rotation.random(n, random_state=np.random.default_rng(0)).as_matrix().reshape(n, 9)
        tra = np.random.default_rng(1).normal(size=(n, 3)) * 100
        poses = orjson.dumps({"poses": [{"cam_R_m2c": a, "cam_t_m2c": b} for a, b in zip(rot, tra, strict=True)]},
                             option=orjson.OPT_SERIALIZE_NUMPY)
        url = f"{server.url}/v1/objects/{oid}/poses/canonicalize"
        attack(f"{n} JSON poses canonicalised ({len(poses) >> 20} MB)", server,
               lambda c: c.post(url, content=poses, headers={"content-type": "application/json"}))
        over = poses[:-2] + b',{"cam_R_m2c":[1,0,0,0,1,0,0,0,1],"cam_t_m2c":[0,0,0]}]}'
        attack(f"{n + 1} JSON poses (one over the limit)", server,
               lambda c: c.post(url, content=over, headers={"content-type": "application/json"}))
        round_two(server, oid)
    finally:
        server.stop()

    # kill -9 during an analysis, restart on the same cache, upload again.
    server = Server(f"sqlite:///{tmp / 'crash.sqlite3'}").start()
    body = npy_bytes(np.random.default_rng(2).normal(size=(1_000_000, 3)) * [1, 2, 3])
    headers = {"content-type": "application/x-npy"}
    threading.Thread(target=lambda: _swallow(lambda: httpx.post(server.url + "/v1/objects", content=body,
                                                                 headers=headers, timeout=120)), daemon=True).start()
    time.sleep(1.5)
    assert server.proc is not None
    workers = children(server.proc.pid)
    server.kill()
    start = time.perf_counter()
    restarted = Server(server.cache_url).start()
    try:
        r = httpx.post(restarted.url + "/v1/objects", content=body, headers=headers, timeout=300)
        orphans = [p for p in workers if alive(p)]
        print(f"{'kill -9 mid-analysis, restart, same upload':<44} {r.status_code:>4} "
              f"{time.perf_counter() - start:8.2f} s   (restart included; the killed server's "
              f"{len(workers)} children left alive: {len(orphans)})")
    finally:
        restarted.stop()


def _swallow(call: Callable[[], object]) -> None:
    try:
        call()
    except httpx.HTTPError:
        pass


if __name__ == "__main__":
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    main()
