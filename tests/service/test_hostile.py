"""Hostile input and faults, each reproduction of the attack report against a real
uvicorn (and the real Redis, db 15): bounded work, no 500s, no stuck objects."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import httpx
import numpy as np
import pytest

from tests.support import shapes
from tests.support.formats import glb, huge_npy_header
from tests.support.servers import (
    REDIS_URL,
    HealthProbe,
    Server,
    alive,
    children,
    claims_held,
    npy_bytes,
    ply_bytes,
    pose_records,
    problem,
    wait_until,
)

pytestmark = pytest.mark.timeout(300)


def slow_cloud(points: int = 1_000_000) -> bytes:
    """Normal points: a million take about four seconds of analysis on this class of machine."""
    return npy_bytes(np.random.default_rng(1).normal(size=(points, 3)) * [1, 2, 3])


# --------------------------------------------------------------------- bounded work
def test_repeated_faces_cost_what_one_face_costs(server: Server):
    tetra = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n" + b"f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n" * 25_000
    with HealthProbe(server.url) as probe:
        r = httpx.post(server.url + "/v1/objects", content=tetra, params={"format": "obj"},
                       headers={"content-type": "application/octet-stream"}, timeout=60)
    assert r.status_code == 201, r.text
    report = r.json()
    assert report["n_faces"] == 4 and report["normalization"]["duplicate_faces"] == 99_996
    assert report["symmetry"]["group"] == "C3"  # a corner tetrahedron: 3-fold about (1, 1, 1)
    assert probe.answered_during() >= 2  # the server answered while it worked (timings: benchmarks.hostile)


def test_analysis_budget_stops_the_worker_and_caches_nothing(tmp_path):
    # The work sizes are the test's own, far on either side of the 0.5 s budget
    # whatever the machine: four million points take some ten seconds here
    # (parsing, validating and hashing alone take more than a second), a box
    # without symmetry analysis takes milliseconds. A fresh worker pays its
    # start-up before it counts as ready, not in a budget.
    srv = Server(f"sqlite:///{tmp_path / 'b.sqlite3'}", env={"PIMECH_ANALYSIS_TIMEOUT_S": "0.5"}).start()
    try:
        body = dict(content=slow_cloud(4_000_000), headers={"content-type": "application/x-npy"}, timeout=120)
        for _ in range(2):  # the second time too: nothing was cached
            p = problem(httpx.post(srv.url + "/v1/objects", **body), 422)
            assert "budget" in p["detail"] and p["limit"] == 0.5
        assert srv.metric("pimech_analyses_total") == 0 and srv.metric("pimech_analysis_timeouts_total") == 2
        # The stopped worker was replaced: a small model still goes through.
        v, f = shapes.box()
        ok = httpx.post(srv.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                        params={"symmetry": "false"}, timeout=60)
        assert ok.status_code == 201
    finally:
        srv.stop()


def test_angle_step_and_max_fold_are_bounded(server: Server):
    v, f = shapes.tetrahedron()
    for params in ({"angle_step_deg": 0.1}, {"max_fold": 500}):
        problem(httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f), params=params,
                           headers={"content-type": "model/ply"}), 422)


def test_nested_gltf_chain_does_not_stall_the_server(server: Server):
    chain = [{"children": [i + 1], "mesh": 0, "translation": [2.0, 0, 0]} for i in range(300)] + [{"mesh": 0}]
    with HealthProbe(server.url) as probe:
        r = httpx.post(server.url + "/v1/objects", content=glb(chain),
                       headers={"content-type": "model/gltf-binary"}, timeout=120)
    assert r.status_code == 201 and r.json()["n_faces"] == 1200
    assert probe.answered_during() >= 2  # the server answered while it worked (timings: benchmarks.hostile)


def test_a_quarter_million_json_poses_do_not_stall_the_server(tmp_path):
    # 250k poses (30 MB of JSON): on the event loop their decoding stalled it for 3-4 s (13.8 s a million)
    srv = Server(f"sqlite:///{tmp_path / 'p.sqlite3'}", "--max-poses", "250000", "--max-upload-mb", "400").start()
    try:
        v, f = shapes.prism(6)
        oid = httpx.post(srv.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                         timeout=60).json()["object_id"]
        import orjson
        from scipy.spatial.transform import Rotation

        n = 250_000
        rot = Rotation.random(n, random_state=np.random.default_rng(0)).as_matrix().reshape(n, 9)
        tra = np.random.default_rng(1).normal(size=(n, 3)) * 100
        body = orjson.dumps({"poses": [{"cam_R_m2c": a, "cam_t_m2c": b} for a, b in zip(rot, tra, strict=True)]},
                            option=orjson.OPT_SERIALIZE_NUMPY)
        url = f"{srv.url}/v1/objects/{oid}/poses/canonicalize"
        with HealthProbe(srv.url) as probe:
            r = httpx.post(url, content=body, headers={"content-type": "application/json"}, timeout=300)
        assert r.status_code == 200 and len(r.json()["poses"]) == n
        assert probe.answered_during() >= 2  # the event loop was stalled for 13.8 s before
        over = body[:-2] + b',{"cam_R_m2c":[1,0,0,0,1,0,0,0,1],"cam_t_m2c":[0,0,0]}]}'
        p = problem(httpx.post(url, content=over, headers={"content-type": "application/json"}, timeout=300), 413)
        assert p["limit"] == n
    finally:
        srv.stop()


# ----------------------------------------------------------------------- crash safety
@pytest.mark.parametrize("cache", ["sqlite", "redis"])
def test_killed_server_leaves_no_stuck_object_and_no_orphan(tmp_path, cache, redis_available):
    url = f"sqlite:///{tmp_path / 'k.sqlite3'}" if cache == "sqlite" else REDIS_URL
    if cache == "redis":
        redis_available.flushdb()
    env = {"PIMECH_CLAIM_TTL_S": "3"}
    first = Server(url, workers=1, env=env).start()
    workers = children(first.proc.pid)
    assert workers
    body = dict(content=slow_cloud(), headers={"content-type": "application/x-npy"}, timeout=120)

    def upload() -> None:
        try:
            httpx.post(first.url + "/v1/objects", **body)
        except httpx.HTTPError:
            pass

    sender = threading.Thread(target=upload, daemon=True)
    sender.start()
    wait_until(lambda: claims_held(url) == 1, what="the analysis holds its claim")
    first.kill()
    deadline = time.time() + 10
    while time.time() < deadline and any(alive(p) for p in workers):
        time.sleep(0.2)
    assert not any(alive(p) for p in workers), "a worker outlived its server"
    second = Server(url, workers=1, env=env).start()
    try:
        r = httpx.post(second.url + "/v1/objects", **body)
        assert r.status_code == 201, r.text  # the dead server's claim expired: computed here
        assert second.metric("pimech_analyses_total") == 1
    finally:
        second.stop()
        if cache == "redis":
            redis_available.flushdb()


# ------------------------------------------------------------------ no 500s, ever
def test_deep_nesting_and_bad_bodies_are_4xx(server: Server):
    v, f = shapes.prism(5)
    oid = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                     timeout=60).json()["object_id"]
    deep = b"[" * 5000 + b"]" * 5000
    problem(httpx.post(server.url + "/v1/objects", content=deep, headers={"content-type": "application/json"}), 400)
    poses = f"{server.url}/v1/objects/{oid}/poses/canonicalize"
    problem(httpx.post(poses, content=b'{"poses": ' + deep + b"}", headers={"content-type": "application/json"}),
            400)
    records, _, _ = pose_records(3)
    p = problem(httpx.post(poses, json={"poses": records, "reference": {"a": 1}}), 422)
    assert "reference" in p["detail"]
    problem(httpx.post(poses, content=huge_npy_header(), headers={"content-type": "application/x-npy"}), 400)
    problem(httpx.post(server.url + "/v1/objects", content=huge_npy_header(),
                       headers={"content-type": "application/x-npy"}), 422)
    cycle = glb([{"children": [1], "mesh": 0}, {"children": [0]}])
    p = problem(httpx.post(server.url + "/v1/objects", content=cycle, headers={"content-type": "model/gltf-binary"}),
                422)
    assert "reached twice" in p["detail"]


def test_keep_alive_survives_errors(server: Server):
    with httpx.Client() as client:
        for _ in range(3):
            problem(client.post(server.url + "/v1/objects", content=b"[" * 5000,
                                headers={"content-type": "application/json"}), 400)
        assert client.get(server.url + "/healthz").status_code == 200


def test_unwritable_sqlite_cache_is_503_and_not_ready(tmp_path):
    """A cache that cannot be written (a full disk; for non-root, a read-only file)."""
    import subprocess

    folder = tmp_path / "fs"
    folder.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)], capture_output=True).returncode == 0
    if os.geteuid() == 0:
        assert mounted, "root could not mount a small tmpfs to fill"
    path = folder / "c.sqlite3"
    srv = Server(f"sqlite:///{path}").start()
    try:
        assert httpx.get(srv.url + "/readyz").status_code == 200
        if mounted:  # fill the disk under the live server
            with open(folder / "filler", "wb") as fh:
                try:
                    while True:
                        fh.write(b"\0" * 65536)
                        fh.flush()
                except OSError:
                    pass
        else:
            for f in folder.iterdir():
                os.chmod(f, 0o444)
            os.chmod(folder, 0o555)
        p = problem(httpx.get(srv.url + "/readyz"), 503)
        assert "cannot be written" in p["detail"]
        v, f = shapes.box(1, 2, 5)
        problem(httpx.post(srv.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                           timeout=60), 503)
    finally:
        srv.stop()
        os.chmod(folder, 0o755)
        if mounted:
            subprocess.run(["umount", "-l", str(folder)], check=False)


def test_unreachable_redis_is_a_clear_startup_error():
    srv = Server("redis://127.0.0.1:1/0")
    with pytest.raises(RuntimeError, match="cannot start: Redis cache"):
        srv.start()


# ------------------------------------------------------------------------ smaller
def test_conditional_get(server: Server):
    missing = "0" * 32
    for tag in ("*", f'"{missing}"'):
        problem(httpx.get(f"{server.url}/v1/objects/{missing}", headers={"if-none-match": tag}), 404)
    v, f = shapes.cyclic(5)
    oid = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                     timeout=60).json()["object_id"]
    for tag in (f'"abc", "{oid}"', f'W/"{oid}"', "*"):
        assert httpx.get(f"{server.url}/v1/objects/{oid}", headers={"if-none-match": tag}).status_code == 304
    assert httpx.get(f"{server.url}/v1/objects/{oid}", headers={"if-none-match": '"abc"'}).status_code == 200


def test_client_file_names_are_not_shared(server: Server):
    v, f = shapes.prism(11)
    r = httpx.post(server.url + "/v1/objects", files={"file": ("../../etc/passwd.ply", ply_bytes(v, f))}, timeout=60)
    assert r.status_code == 201 and r.json()["source"] == "<upload>"


def test_upload_form_errors(server: Server):
    url = server.url + "/v1/objects"
    v, f = shapes.box()
    data = ply_bytes(v, f)
    problem(httpx.post(url, files=[("file", ("a.ply", data)), ("file", ("b.ply", data))]), 400)
    p = problem(httpx.post(url, content=data, params={"format": "exe"},
                           headers={"content-type": "application/octet-stream"}), 415)
    assert "ply" in p["supported_formats"]
    problem(httpx.post(url, json={"points": [["1", "2", "3"]] * 5}), 422)
    problem(httpx.post(url, json={"points": [[True, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]}), 422)
    huge_index = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -99999999999999999999999\n"
    p = problem(httpx.post(url, content=huge_index, headers={"content-type": "model/obj"}), 422)
    assert "out of range" in p["detail"]
    problem(httpx.post(url, content=npy_bytes(np.zeros((5, 3), dtype="timedelta64[s]")),
                       headers={"content-type": "application/x-npy"}), 422)
    records, _, _ = pose_records(2)
    records[1]["cam_t_m2c"] = ["1", 2, 3]
    oid = httpx.post(url, content=data, headers={"content-type": "model/ply"}, timeout=60).json()["object_id"]
    p = problem(httpx.post(f"{url}/{oid}/poses/to-principal", json={"poses": records}), 422)
    assert p["index"] == 1


def test_slow_body_gets_408(tmp_path):
    import socket

    srv = Server(f"sqlite:///{tmp_path / 's.sqlite3'}", env={"PIMECH_BODY_TIMEOUT_S": "1"}).start()
    try:
        with socket.create_connection(("127.0.0.1", srv.port)) as sock:
            sock.sendall(b"POST /v1/objects HTTP/1.1\r\nHost: x\r\nContent-Type: model/ply\r\n"
                         b"Content-Length: 1000\r\n\r\nply\n")
            sock.settimeout(10)
            answer = sock.recv(4096)
        assert answer.startswith(b"HTTP/1.1 408") and b"application/problem+json" in answer
    finally:
        srv.stop()


def test_same_mesh_in_every_format_is_one_object(server: Server, tmp_path):
    import trimesh

    from tests.support.formats import write_mesh

    v, f = shapes.prism(9)
    ids = set()
    for fmt in ("obj", "off", "stl", "ply"):
        data = write_mesh(v, f, tmp_path / "m", fmt).read_bytes()
        r = httpx.post(server.url + "/v1/objects", content=data, params={"format": fmt},
                       headers={"content-type": "application/octet-stream"}, timeout=60)
        ids.add(r.json()["object_id"])
    del trimesh
    assert len(ids) == 1


def test_given_symmetries_over_http(server: Server):
    v, f = shapes.prism(6)
    v = v * 20 + [3.0, 4.0, 5.0]
    detected = httpx.post(server.url + "/v1/objects", content=ply_bytes(v, f), headers={"content-type": "model/ply"},
                          timeout=60).json()
    entry = detected["bop"]
    by_part = httpx.post(server.url + "/v1/objects", timeout=60,
                         files={"file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, json.dumps(entry))})
    assert by_part.status_code == 201, by_part.text
    given = by_part.json()
    assert given["symmetry"]["source"] == "given" and given["symmetry"]["group"] == "D6"
    assert given["object_id"] != detected["object_id"]
    assert "pimech-warning" not in by_part.headers
    # Another tool's key beside the symmetries is read past, and the answer says which.
    dope_entry = json.dumps({**entry, "align_axes": [{"object": [0, 0, 1]}]})
    dope = httpx.post(server.url + "/v1/objects", timeout=60,
                      files={"file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, dope_entry)})
    assert dope.status_code == 200 and dope.json()["object_id"] == given["object_id"]
    assert dope.headers["pimech-warning"] == "symmetries: ignored 'align_axes'"
    misspelt = {"symmetries_discret": entry["symmetries_discrete"]}
    refused = problem(httpx.post(server.url + "/v1/objects", timeout=60, files={
        "file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, json.dumps(misspelt))}), 422)
    assert "did you mean 'symmetries_discrete'" in refused["detail"]
    first_only = {"symmetries_discrete": entry["symmetries_discrete"][:1]}
    points = httpx.post(server.url + "/v1/objects", timeout=60, json={"points": v.tolist(), "symmetries": first_only})
    assert points.status_code == 201 and points.json()["symmetry"]["source"] == "given"
    bad = {"symmetries_discrete": [[1, 0, 0]]}
    problem(httpx.post(server.url + "/v1/objects", timeout=60,
                       files={"file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, json.dumps(bad))}), 422)
    problem(httpx.post(server.url + "/v1/objects", timeout=60,
                       files={"file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, "{not json")}), 400)


def test_sigterm_stops_within_seconds(tmp_path):
    srv = Server(f"sqlite:///{tmp_path / 't.sqlite3'}").start()
    srv.proc.send_signal(signal.SIGTERM)
    srv.proc.wait(timeout=60)  # a generous bound: graceful shutdown is given 8 s
