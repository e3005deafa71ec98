"""Hostile input, round 2: bounded memory and time for every body, against a real uvicorn.

Memory is asserted as generous bounds on the growth of the server's resident
set (the server and its worker processes, read from /proc); time as deadlines
the tests set themselves. No assertion is a timing.
"""

from __future__ import annotations

import json
import re
import socket

import httpx
import numpy as np
import pytest

from tests.support import shapes
from tests.support.servers import Server, ply_bytes, problem, rss, wait_until

pytestmark = pytest.mark.timeout(300)

ARROW = "application/vnd.apache.arrow.stream"
MB = 1 << 20
#: Growth of the server's memory that an attack must stay under (the issue's bound).
RSS_BOUND = 300 * MB


def answer_of(sock: socket.socket) -> bytes:
    """One whole HTTP response from ``sock`` (headers and ``content-length`` bytes of body)."""
    sock.settimeout(30)
    data = b""
    while b"\r\n\r\n" not in data:
        more = sock.recv(65536)
        if not more:
            return data
        data += more
    head, _, body = data.partition(b"\r\n\r\n")
    length = next((int(line.split(b":")[1]) for line in head.split(b"\r\n")
                   if line.lower().startswith(b"content-length:")), 0)
    while len(body) < length:
        more = sock.recv(65536)
        if not more:
            break
        body += more
    return head + b"\r\n\r\n" + body


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    cache = tmp_path_factory.mktemp("bodies") / "cache.sqlite3"
    env = {"PIMECH_HEADER_TIMEOUT_S": "1", "PIMECH_BODY_DEADLINE_S": "3", "PIMECH_MAX_BODY_MEMORY_MB": "64"}
    server = Server(f"sqlite:///{cache}", "--max-upload-mb", "64", env=env).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def box_id(srv):
    v, f = shapes.box(1, 2, 3)
    r = httpx.post(srv.url + "/v1/objects", content=ply_bytes(v * 10, f), headers={"content-type": "model/ply"},
                   timeout=120)
    assert r.status_code in (200, 201), r.text
    return r.json()["object_id"]


def pose_columns(pa, n: int):
    rot = pa.FixedSizeListArray.from_arrays(pa.array(np.tile(np.eye(3).reshape(9), n)), 9)
    tra = pa.FixedSizeListArray.from_arrays(pa.array(np.tile([0.0, 0.0, 100.0], n)), 3)
    return rot, tra


def stream(pa, table_or_batches, schema=None, compression=None) -> bytes:
    batches = table_or_batches if isinstance(table_or_batches, list) else table_or_batches.to_batches()
    sink = pa.BufferOutputStream()
    options = pa.ipc.IpcWriteOptions(compression=compression)
    with pa.ipc.new_stream(sink, schema or batches[0].schema, options=options) as writer:
        for batch in batches:
            writer.write_batch(batch)
    return sink.getvalue().to_pybytes()


def test_arrow_decompression_bomb_is_refused_before_decoding(srv, box_id):
    pa = pytest.importorskip("pyarrow")
    rot, tra = pose_columns(pa, 1)
    zeros = pa.array([b"\0" * (64 * MB)], pa.binary())
    batch = pa.RecordBatch.from_arrays([rot, tra, zeros], names=["cam_R_m2c", "cam_t_m2c", "padding"])
    bomb = stream(pa, [batch] * 16, compression="zstd")  # 1 GB decoded, a few hundred KB sent
    assert len(bomb) < 2 * MB
    before = rss(srv.proc.pid)
    for _ in range(3):
        r = httpx.post(f"{srv.url}/v1/objects/{box_id}/poses/to-principal", content=bomb,
                       headers={"content-type": ARROW}, timeout=120)
        assert "decodes to more than" in problem(r, 413)["detail"]
        assert httpx.get(srv.url + "/healthz").status_code == 200  # still answering between attacks
    assert rss(srv.proc.pid) - before < RSS_BOUND


def test_malformed_arrow_bodies_are_4xx(srv, box_id):
    pa = pytest.importorskip("pyarrow")
    rot, tra = pose_columns(pa, 2)
    url = f"{srv.url}/v1/objects/{box_id}/poses/to-principal"

    def post(body: bytes) -> httpx.Response:
        return httpx.post(url, content=body, headers={"content-type": ARROW}, timeout=60)

    dup = pa.Table.from_arrays([rot, tra, rot], names=["cam_R_m2c", "cam_t_m2c", "cam_R_m2c"])
    assert "appears 2 times" in problem(post(stream(pa, dup)), 400)["detail"]
    named = stream(pa, pa.Table.from_arrays([rot, tra, pa.array([1, 2])], names=["cam_R_m2c", "cam_t_m2c", "zz"]))
    assert "not UTF-8" in problem(post(named.replace(b"zz", b"z\xff")), 400)["detail"]
    good = stream(pa, pa.Table.from_arrays([pa.array([list(np.eye(3).reshape(9))] * 2), tra],
                                           names=["cam_R_m2c", "cam_t_m2c"]))
    assert post(good).status_code == 200
    rng = np.random.default_rng(7)
    statuses = set()
    for _ in range(150):  # offsets past their values, short buffers, bad lengths: 4xx, never 500
        body = bytearray(good)
        for k in rng.integers(0, len(body), size=3):
            body[k] = int(rng.integers(0, 256))
        statuses.add(post(bytes(body)).status_code)
    assert statuses <= {200, 400, 413, 422}, statuses


def held(srv) -> float:
    return srv.metric("pimech_request_body_bytes")


def test_declared_lengths_reserve_no_memory(srv):
    before = rss(srv.proc.pid)
    sockets = []
    for _ in range(8):
        s = socket.create_connection(("127.0.0.1", srv.port))
        s.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                  b"Content-Length: 60000000\r\n\r\nply\n")
        sockets.append(s)
    wait_until(lambda: held(srv) == 8 * 4, what="8 bodies begun")
    grown = rss(srv.proc.pid) - before
    assert httpx.get(srv.url + "/healthz").status_code == 200  # answered while they wait
    for s in sockets:
        s.close()
    assert grown < 100 * MB, grown  # 8 x 60 MB were reserved up front before
    wait_until(lambda: held(srv) == 0, what="the bodies freed")


def test_aborted_uploads_are_freed_at_once_and_quiet(srv):
    errors_before = srv.metric("pimech_internal_errors_total")
    left_before = srv.metric("pimech_client_disconnects_total")
    before = rss(srv.proc.pid)
    chunk = b"\0" * MB
    for _ in range(6):
        with socket.create_connection(("127.0.0.1", srv.port)) as s:
            s.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                      b"Content-Length: 60000000\r\n\r\n")
            for _ in range(40):
                s.sendall(chunk)
    wait_until(lambda: srv.metric("pimech_client_disconnects_total") >= left_before + 6, what="6 disconnects")
    assert held(srv) == 0
    assert srv.metric("pimech_internal_errors_total") == errors_before  # not an unexpected error
    assert rss(srv.proc.pid) - before < 150 * MB  # 6 x 40 MB stayed held before


def test_bodies_together_stay_within_the_body_memory(srv):
    budget = 64 * MB
    with socket.create_connection(("127.0.0.1", srv.port)) as first:
        first.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                      b"Content-Length: %d\r\n\r\n" % budget + b"\0" * (budget - 5))
        wait_until(lambda: held(srv) == budget - 5, what="the first body received")
        with socket.create_connection(("127.0.0.1", srv.port)) as second:
            second.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                           b"Content-Length: 10\r\n\r\n0123456789")
            answer = answer_of(second)
    assert answer.startswith(b"HTTP/1.1 503") and b"too many uploads" in answer and b"retry-after: " in answer
    wait_until(lambda: held(srv) == 0, what="the bodies freed")


def drip(sock: socket.socket, byte: bytes, count: int, interval_s: float) -> bytes:
    """Send ``byte`` every ``interval_s`` until the server answers (or ``count`` bytes); the answer."""
    sock.settimeout(interval_s)
    for _ in range(count):
        try:
            sock.sendall(byte)
            if sock.recv(1, socket.MSG_PEEK):
                break
        except TimeoutError:
            continue
        except OSError:
            break
    return answer_of(sock)


def test_dripped_headers_and_slow_bodies_meet_their_deadlines(srv):
    with socket.create_connection(("127.0.0.1", srv.port)) as s:
        s.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\n")
        answer = drip(s, b"X", 400, 0.05)  # each byte would reset uvicorn's keep-alive timer
        assert answer.startswith(b"HTTP/1.1 408") and b"headers did not arrive" in answer, answer[:300]
        head, _, body = answer.partition(b"\r\n\r\n")
        rid = re.search(rb"\r\nx-request-id: ([0-9a-f]{32})\r\n", head)  # written by the protocol itself
        assert rid and json.loads(body)["request_id"] == rid.group(1).decode()
    with socket.create_connection(("127.0.0.1", srv.port)) as s:
        s.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\nContent-Length: 100\r\n\r\n")
        answer = drip(s, b"p", 99, 0.1)  # never stalls, but the whole body has 3 s
        assert answer.startswith(b"HTTP/1.1 408") and b"took longer than 3 s" in answer, answer[:300]


def test_symmetries_parts_are_bounded_and_strict(srv):
    v, f = shapes.prism(6)
    model = ply_bytes(v * 10, f)

    def post(symmetries: str) -> httpx.Response:
        return httpx.post(srv.url + "/v1/objects", files={"file": ("m.ply", model), "symmetries": (None, symmetries)},
                          timeout=120)

    half_turn = [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    huge = json.dumps({"symmetries_discrete": [half_turn] * 40_000})
    assert "exceeds" in problem(post(huge), 413)["detail"]
    assert "at most 240" in problem(post(json.dumps({"symmetries_discrete": [half_turn] * 1000})), 422)["detail"]
    mapping = json.dumps({"1": {"symmetries_discrete": [half_turn]}, "2": {}})
    assert "mapping of 2 entries" in problem(post(mapping), 422)["detail"]
    assert "did you mean" in problem(post(json.dumps({"symmetries_discret": [half_turn]})), 422)["detail"]
    far = json.dumps({"symmetries_continuous": [{"axis": [0, 0, 1], "offset": [1e200, 1e200, 0]}]})
    assert "beyond 1e+100" in problem(post(far), 422)["detail"]


def test_report_page_sends_its_policy(srv, box_id):
    r = httpx.get(f"{srv.url}/v1/objects/{box_id}/view")
    assert r.status_code == 200
    policy = r.headers["content-security-policy"]
    assert "frame-ancestors 'none'" in policy and "script-src 'self'" in policy and "default-src 'none'" in policy
    assert r.headers["x-content-type-options"] == "nosniff"
    assert httpx.get(srv.url + "/healthz").headers["x-content-type-options"] == "nosniff"


def test_connections_past_the_limit_get_503(tmp_path):
    server = Server(f"sqlite:///{tmp_path / 'c.sqlite3'}", env={"PIMECH_MAX_CONNECTIONS": "5"}).start()

    def upload_in_progress() -> socket.socket:
        s = socket.create_connection(("127.0.0.1", server.port))
        s.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                  b"Content-Length: 1000\r\n\r\nply\n")
        return s

    try:
        held_open = [upload_in_progress() for _ in range(3)]
        wait_until(lambda: held(server) == 3 * 4, what="3 bodies begun")  # its own request is the 4th
        held_open.append(upload_in_progress())  # now 4 of 5: a new connection makes 5, over the limit
        with socket.create_connection(("127.0.0.1", server.port)) as s:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            answer = answer_of(s)
            assert answer.startswith(b"HTTP/1.1 503") and b"application/problem+json" in answer, answer
            assert b"retry-after: 5" in answer and b"too many connections" in answer
        for s in held_open:
            s.close()
        wait_until(lambda: held(server) == 0, what="the bodies freed")
        assert httpx.get(server.url + "/healthz").status_code == 200
    finally:
        server.stop()
