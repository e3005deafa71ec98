"""pimech.client against a real server with tokens: every model form, 100k poses each way equal
to the in-process library, one exception class per problem, 503s retried after Retry-After
within a bounded wait, connection errors retried then raised."""

from __future__ import annotations

import logging
import threading
import time

import httpx
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from pimech import labels, poseio
from pimech.client import (
    BadRequest,
    Client,
    Forbidden,
    NotFound,
    ServiceUnavailable,
    ServiceUnreachable,
    Unauthorized,
    Unprocessable,
)
from pimech.report import Report
from pimech.tokens import add_token
from tests.support import shapes
from tests.support.servers import Server, free_port, ply_bytes


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    folder = tmp_path_factory.mktemp("client")
    tokens = {"write": add_token(folder / "tokens", "write", "w"), "read": add_token(folder / "tokens", "read", "r")}
    srv = Server(f"sqlite:///{folder / 'c.sqlite3'}", "--tokens-file", str(folder / "tokens"),
                 "--max-poses", "200000", "--max-upload-mb", "64").start()
    yield srv, tokens
    srv.stop()


@pytest.fixture(scope="module")
def d5(service):
    srv, tokens = service
    v, f = shapes.prism(5, 20.0, 30.0)
    with Client(srv.url, token=tokens["write"]) as client:
        return client.upload(ply_bytes(v, f), media_type="model/ply")


def test_every_model_form_gives_the_same_object(service, d5, tmp_path):
    srv, tokens = service
    v, f = shapes.prism(5, 20.0, 30.0)
    path = tmp_path / "prism.ply"
    path.write_bytes(ply_bytes(v, f))
    with Client(srv.url, token=tokens["write"]) as client:
        assert d5["symmetry"]["group"] == "D5"
        assert client.upload(path)["object_id"] == d5["object_id"]
        assert client.upload(trimesh.Trimesh(v, f, process=False))["object_id"] == d5["object_id"]
        cloud = client.upload(np.random.default_rng(3).normal(size=(2000, 3)) * [1, 2, 3], symmetry=False)
        assert cloud["kind"] == "point_cloud" and cloud.get("symmetry") is None
        given = client.upload(path, symmetries={"symmetries_discrete": [], "symmetries_continuous": []})
        assert given["symmetry"]["source"] == "given" and given["symmetry"]["group"] == "C1"
        assert client.report(d5["object_id"]) == d5
        assert client.bop_entry(d5["object_id"])["diameter"] > 0


@pytest.mark.parametrize("operation", labels.OPERATIONS)
def test_100k_poses_each_way_equal_the_library(service, d5, operation):
    srv, tokens = service
    rng = np.random.default_rng(7)
    rotations = Rotation.random(100_000, random_state=rng).as_matrix()
    translations = rng.normal(size=(100_000, 3)) * 300
    reference = Rotation.random(random_state=rng).as_matrix() if operation == "canonicalize" else None
    with Client(srv.url, token=tokens["read"]) as client:
        out = client.poses(d5["object_id"], operation, rotations, translations, reference=reference)
    poseio.load_kernels()  # the server's path (compiled conversions); numpy's agrees to an ulp or two
    local = labels.convert(Report.from_dict(d5), operation, rotations, translations, reference=reference)
    assert out["cam_R_m2c"].shape == (100_000, 3, 3) and out["cam_t_m2c"].shape == (100_000, 3)
    np.testing.assert_array_equal(out["cam_R_m2c"], local.rotation)
    np.testing.assert_array_equal(out["cam_t_m2c"], local.translation)
    if operation == "canonicalize":
        np.testing.assert_array_equal(out["sym_index"], local.sym_index)
        np.testing.assert_array_equal(out["sym_angle_deg"], local.sym_angle_deg)
    else:
        assert "sym_index" not in out


def test_each_problem_raises_its_class_with_status_title_and_detail(service, d5):
    srv, tokens = service
    eye, zero = np.eye(3)[None], np.zeros((1, 3))
    with Client(srv.url) as anonymous, pytest.raises(Unauthorized) as exc:
        anonymous.report(d5["object_id"])
    assert (exc.value.status, exc.value.title) == (401, "Unauthorized") and "token" in exc.value.detail
    with Client(srv.url, token=tokens["read"]) as reader:
        with pytest.raises(Forbidden):
            reader.upload(np.eye(4)[:, :3] * 10)
        with pytest.raises(NotFound) as missing:
            reader.report("0" * 32)
        assert missing.value.request_id
        with pytest.raises(Unprocessable) as bad:
            reader.poses(d5["object_id"], "to-principal", np.ones((1, 3, 3)), zero)
        assert bad.value.status == 422 and bad.value.body["index"] == 0
        with pytest.raises(BadRequest):
            reader.request("POST", f"/v1/objects/{d5['object_id']}/poses/to-principal", content=b"{",
                           headers={"Content-Type": "application/json"})
        assert reader.poses(d5["object_id"], "to-original", eye, zero)["cam_R_m2c"].shape == (1, 3, 3)


#: What the stalled upload holds: all but 256 bytes of the 1 MB body memory, less than the next upload.
HELD = (1 << 20) - 256


def test_a_busy_service_is_retried_after_retry_after_within_the_bounded_wait(tmp_path):
    """Bodies held by a stalled upload fill the service's body memory: a new upload gets 503
    (Retry-After 1) until that upload finishes."""
    srv = Server(f"sqlite:///{tmp_path / 'b.sqlite3'}", "--max-upload-mb", "1", "--max-body-memory-mb", "1",
                 "--retry-after-s", "1").start()
    release, started = threading.Event(), threading.Event()

    def stalled():
        yield b"ply\n" + b" " * (HELD - 4)
        started.set()
        release.wait(120)
        yield b"\n"

    holder = threading.Thread(target=lambda: httpx.post(srv.url + "/v1/objects", content=stalled(), timeout=180,
                                                        headers={"content-type": "model/ply"}), daemon=True)
    v, f = shapes.prism(6, 20.0, 30.0)
    retries: list[str] = []

    class Seen(logging.Handler):
        def emit(self, record):
            retries.append(record.getMessage())
            if len(retries) == 2:
                release.set()  # the second 503 seen: let the stalled upload end

    handler = Seen()
    logging.getLogger("pimech.client").addHandler(handler)
    logging.getLogger("pimech.client").setLevel(logging.INFO)
    try:
        holder.start()
        assert started.wait(60)
        deadline = time.monotonic() + 60  # a bound on a condition, not a timing
        while srv.metric("pimech_request_body_bytes") < HELD:
            assert time.monotonic() < deadline, "the stalled body never arrived"
            time.sleep(0.05)
        with Client(srv.url, max_wait_s=1.5) as impatient, pytest.raises(ServiceUnavailable) as busy:
            impatient.upload(ply_bytes(v, f), media_type="model/ply")
        assert busy.value.status == 503 and len(retries) == 1  # one wait of 1 s fits 1.5 s, a second does not
        with Client(srv.url, max_wait_s=60) as patient:
            report = patient.upload(ply_bytes(v, f), media_type="model/ply")
        assert report["symmetry"]["group"] == "D6" and len(retries) >= 2
        assert all("503" in message for message in retries)
    finally:
        release.set()
        logging.getLogger("pimech.client").removeHandler(handler)
        srv.stop()


def test_connection_errors_are_retried_then_raised(caplog):
    caplog.set_level(logging.INFO, logger="pimech.client")
    with Client(f"http://127.0.0.1:{free_port()}", attempts=3, max_wait_s=10) as client, \
            pytest.raises(ServiceUnreachable, match="after 3 attempts"):
        client.report("0" * 32)
    assert sum("connection error" in r.getMessage() for r in caplog.records) == 2
