"""Request ids for a platform: every answer carries ``X-Request-ID``, a client's safe id is kept,
and every problem body names the id of its answer."""

from __future__ import annotations

import httpx
import pytest

from tests.support.servers import Server, problem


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
