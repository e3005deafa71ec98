"""Request ids for a platform: every answer carries ``X-Request-ID``, a client's safe id is kept,
and every problem body names the id of its answer."""

from __future__ import annotations

import json

import httpx
import pytest

from tests.support import shapes
from tests.support.servers import Server, ply_bytes, problem


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    server = Server(f"sqlite:///{tmp_path_factory.mktemp('rid') / 'r.sqlite3'}",
                    env={"PIMECH_CORS_ORIGINS": "http://127.0.0.1:9"}).start()
    yield server
    server.stop()


def test_every_answer_has_an_id_and_problems_name_it(srv):
    answers = [httpx.get(srv.url + "/healthz"), httpx.get(srv.url + "/metrics"),
               httpx.get(srv.url + "/v1/objects/" + "0" * 32),
               httpx.post(srv.url + "/v1/objects", content=b"{", headers={"content-type": "application/json"}),
               httpx.options(srv.url + "/v1/objects", headers={"Origin": "http://127.0.0.1:9",
                                                               "Access-Control-Request-Method": "POST"})]
    ids = [a.headers["x-request-id"] for a in answers]
    assert all(len(i) == 32 for i in ids) and len(set(ids)) == len(ids)  # generated, one per answer
    for answer in answers[2:4]:
        body = problem(answer, answer.status_code)
        assert body["request_id"] == answer.headers["x-request-id"]


@pytest.mark.parametrize("given, kept", [("trace-42.a_B", True), ("x" * 64, True), ("x" * 65, False),
                                         ("a b", False), ("id;drop", False), ("", False)])
def test_a_clients_id_is_kept_when_it_is_a_short_safe_token(srv, given, kept):
    r = httpx.get(srv.url + "/v1/objects/" + "0" * 32, headers={"X-Request-ID": given})
    rid = r.headers["x-request-id"]
    assert (rid == given) is kept and (kept or len(rid) == 32)
    assert r.json()["request_id"] == rid


def test_json_logs_are_one_object_per_line_with_no_body_nor_token(tmp_path):
    srv = Server(f"sqlite:///{tmp_path / 'l.sqlite3'}", "--log-format", "json").start()
    try:
        v, f = shapes.prism(5)
        marker = {"symmetries_discrete": [], "written_by_secret_tool_77": 1}
        up = httpx.post(srv.url + "/v1/objects", headers={"Authorization": "Bearer tok-SECRET-99",
                                                          "X-Request-ID": "upload-1"},
                        files={"file": ("m.ply", ply_bytes(v, f)), "symmetries": (None, json.dumps(marker))})
        assert up.status_code == 201, up.text
        object_id = up.json()["object_id"]
        missing = httpx.get(srv.url + "/v1/objects/" + "0" * 32)
    finally:
        srv.stop()
    text = srv.proc.stderr.read().decode()
    lines = [json.loads(line) for line in text.splitlines() if line.strip()]  # every line parses
    assert lines and all({"time", "level", "logger", "message", "request_id"} <= set(line) for line in lines)
    access = [line for line in lines if line["logger"] == "pimech.access"]
    upload = next(line for line in access if line["request_id"] == "upload-1")
    assert (upload["method"], upload["route"], upload["status"]) == ("POST", "/v1/objects", 201)
    assert upload["duration_s"] >= 0
    looked_up = next(line for line in access if line["request_id"] == missing.headers["x-request-id"])
    assert (looked_up["route"], looked_up["status"], looked_up["object_id"]) == \
        ("/v1/objects/{object_id}", 404, "0" * 32)
    assert "tok-SECRET-99" not in text and "secret_tool_77" not in text and object_id  # no token, no body
