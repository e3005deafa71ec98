"""Tokens over a real server: 401 and 403 as problems, the open probes, answers kept private,
a SIGHUP reload with a request in flight, no token in the logs, and the report page for a person
who signs in (in Debian's Chromium)."""

from __future__ import annotations

import json
import signal
import threading
import time

import httpx
import pytest

from pimech.tokens import add_token, revoke_token
from tests.support import shapes
from tests.support.browser import PAGE_TIMEOUT_MS, open_page
from tests.support.servers import Server, ply_bytes, problem


@pytest.fixture(scope="module")
def tokens_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("tokens") / "tokens"
    return path, {"writer": add_token(path, "write", "writer"), "reader": add_token(path, "read", "reader")}


@pytest.fixture(scope="module")
def guarded(tmp_path_factory, tokens_file):
    path, _ = tokens_file
    srv = Server(f"sqlite:///{tmp_path_factory.mktemp('tok') / 'c.sqlite3'}", "--tokens-file", str(path),
                 "--log-format", "json").start()
    yield srv
    srv.stop()


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def model() -> bytes:
    v, f = shapes.prism(5, 20.0, 30.0)
    return ply_bytes(v, f)


@pytest.fixture(scope="module")
def object_id(guarded, tokens_file):
    r = httpx.post(guarded.url + "/v1/objects", content=model(), timeout=120,
                   headers={"content-type": "model/ply", **bearer(tokens_file[1]["writer"])})
    assert r.status_code in (200, 201), r.text
    return r.json()["object_id"]


def test_no_token_or_an_unknown_one_is_401_with_a_bearer_challenge(guarded, object_id):
    for headers in ({}, bearer("pimech_not-a-token"), {"Authorization": "Basic dXNlcjpwYXNz"}):
        for method, path in (("GET", f"/v1/objects/{object_id}"), ("GET", f"/v1/objects/{object_id}/bop"),
                             ("POST", f"/v1/objects/{object_id}/poses/to-principal"), ("POST", "/v1/objects")):
            r = httpx.request(method, guarded.url + path, headers=headers, content=b"{}")
            problem(r, 401)
            assert r.headers["www-authenticate"].startswith('Bearer realm="pimech"'), r.headers
    assert 'error="invalid_token"' in httpx.get(guarded.url + f"/v1/objects/{object_id}",
                                                headers=bearer("pimech_nope")).headers["www-authenticate"]


def test_a_read_token_reads_and_converts_but_cannot_upload(guarded, tokens_file, object_id):
    reader = bearer(tokens_file[1]["reader"])
    assert httpx.get(guarded.url + f"/v1/objects/{object_id}", headers=reader).status_code == 200
    poses = {"poses": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]}]}
    r = httpx.post(guarded.url + f"/v1/objects/{object_id}/poses/canonicalize", json=poses, headers=reader)
    assert r.status_code == 200, r.text
    r = httpx.post(guarded.url + "/v1/objects", content=model(), headers={"content-type": "model/ply", **reader})
    body = problem(r, 403)
    assert "reader" in body["detail"] and 'scope="write"' in r.headers["www-authenticate"]


def test_probes_metrics_and_the_schema_stay_open(guarded):
    for path in ("/healthz", "/readyz", "/metrics", "/openapi.json"):
        assert httpx.get(guarded.url + path).status_code == 200, path


def test_answers_are_private_to_their_caller_and_still_revalidate(guarded, tokens_file, object_id):
    reader = bearer(tokens_file[1]["reader"])
    for path in (f"/v1/objects/{object_id}", f"/v1/objects/{object_id}/bop", f"/v1/objects/{object_id}/view"):
        r = httpx.get(guarded.url + path, headers=reader)
        assert r.status_code == 200, (path, r.text[:200])
        assert "public" not in r.headers["cache-control"] and "private" in r.headers["cache-control"], path
        assert "Authorization" in r.headers["vary"], path
    again = httpx.get(guarded.url + f"/v1/objects/{object_id}", headers={**reader, "If-None-Match": f'"{object_id}"'})
    assert again.status_code == 304 and again.headers["etag"] == f'"{object_id}"'
    assert "private" in again.headers["cache-control"]


def test_the_page_session_signs_in_by_form_and_writes_only_from_the_service_itself(guarded, tokens_file, object_id):
    view = f"/v1/objects/{object_id}/view"
    first = httpx.get(guarded.url + view, headers={"Accept": "text/html"})
    assert first.status_code == 303 and first.headers["location"] == f"/login?next={view}"
    wrong = httpx.post(guarded.url + "/login", data={"token": "pimech_wrong", "next": view})
    assert wrong.status_code == 401 and "set-cookie" not in wrong.headers
    signed = httpx.post(guarded.url + "/login", data={"token": tokens_file[1]["writer"], "next": view})
    assert signed.status_code == 303 and signed.headers["location"] == view
    cookie = signed.headers["set-cookie"]
    assert "HttpOnly" in cookie and "samesite=strict" in cookie.lower()
    assert tokens_file[1]["writer"] not in signed.headers["location"]
    jar = signed.cookies
    assert httpx.get(guarded.url + view, cookies=jar).status_code == 200
    elsewhere = httpx.post(guarded.url + "/v1/objects", content=model(), cookies=jar,
                           headers={"content-type": "model/ply", "Sec-Fetch-Site": "same-site"})
    problem(elsewhere, 403)
    own = httpx.post(guarded.url + "/v1/objects", content=model(), cookies=jar, timeout=120,
                     headers={"content-type": "model/ply", "Sec-Fetch-Site": "same-origin"})
    assert own.status_code in (200, 201), own.text
    away = httpx.post(guarded.url + "/login",
                      data={"next": "https://evil.example/x", "token": tokens_file[1]["reader"]})
    assert away.headers["location"].startswith("/")  # never sent off the service


def test_a_login_form_is_read_within_the_body_limits(guarded):
    too_long = httpx.post(guarded.url + "/login", content=b"token=" + b"x" * 5000,
                          headers={"content-type": "application/x-www-form-urlencoded"})
    assert problem(too_long, 413)["limit"] == 4096


def test_a_person_with_a_token_opens_the_report_page_in_chromium(browser, guarded, tokens_file, object_id):
    page, errors, outside = open_page(browser, guarded.url + f"/v1/objects/{object_id}/view", (guarded.url,))
    page.wait_for_selector("#token", timeout=PAGE_TIMEOUT_MS)  # sent to sign in first
    assert "/login?next=" in page.url
    page.fill("#token", tokens_file[1]["reader"])
    page.click("button[type=submit]")
    page.wait_for_selector("body[data-ready]", timeout=PAGE_TIMEOUT_MS)
    assert page.get_attribute("body", "data-ready") == "true", page.inner_text("#status")
    assert page.url.endswith(f"/v1/objects/{object_id}/view")
    assert page.evaluate("document.cookie") == ""  # HttpOnly: no script of any page reads it
    assert page.inner_text("#group") == "D5"
    assert errors == [] and outside == []
    page.close()


def test_sighup_reloads_the_tokens_without_dropping_a_request_in_flight(tmp_path):
    path = tmp_path / "tokens"
    old = add_token(path, "write", "old")
    srv = Server(f"sqlite:///{tmp_path / 'h.sqlite3'}", "--tokens-file", str(path), "--log-format", "json").start()
    try:
        body, half = model(), threading.Event()
        go_on = threading.Event()

        def chunks():
            yield body[: len(body) // 2]
            half.set()
            assert go_on.wait(60)
            yield body[len(body) // 2:]

        answer: list[httpx.Response] = []
        upload = threading.Thread(target=lambda: answer.append(httpx.post(
            srv.url + "/v1/objects", content=chunks(), timeout=120,
            headers={"content-type": "model/ply", **bearer(old)})))
        upload.start()
        assert half.wait(60)
        # Half the body handed to the client is not half the body received: wait until the server
        # holds some of it, so the request was authorised (its headers read) before the reload.
        deadline = time.monotonic() + 60  # a bound on a condition, not a timing
        while srv.metric("pimech_request_body_bytes") <= 0:
            assert time.monotonic() < deadline, "the upload never reached the server"
            time.sleep(0.05)
        new = add_token(path, "read", "new")
        revoke_token(path, "old")
        srv.proc.send_signal(signal.SIGHUP)
        deadline = time.monotonic() + 60  # a bound on a condition, not a timing
        while httpx.get(srv.url + "/v1/objects/" + "0" * 32, headers=bearer(new)).status_code == 401:
            assert time.monotonic() < deadline, "the reload was not applied"
            time.sleep(0.05)
        go_on.set()
        upload.join(120)
        assert answer and answer[0].status_code == 201, answer  # checked when it began: it completes
        problem(httpx.get(srv.url + "/v1/objects/" + "0" * 32, headers=bearer(old)), 401)
        assert srv.metric('pimech_token_reloads_total{result="ok"}') == 1
        path.write_text("write not-a-digest broken\n")  # a bad file keeps the tokens in force
        srv.proc.send_signal(signal.SIGHUP)
        while srv.metric('pimech_token_reloads_total{result="failed"}') < 1:
            assert time.monotonic() < deadline + 60, "the failed reload was not counted"
            time.sleep(0.05)
        assert httpx.get(srv.url + "/v1/objects/" + "0" * 32, headers=bearer(new)).status_code == 404
    finally:
        srv.stop()
    text = srv.proc.stderr.read().decode()
    lines = [json.loads(line) for line in text.splitlines() if line.strip()]
    assert old not in text and new not in text  # never logged
    messages = [line["message"] for line in lines]
    assert any("tokens file reloaded: 1 tokens" in m for m in messages)
    access = [line for line in lines if line["logger"] == "pimech.access" and line.get("route") == "/v1/objects"]
    assert access and access[0]["token_name"] == "old"
    assert any("not reloaded" in m for m in messages), messages


def test_a_bad_tokens_file_stops_the_start_with_one_line(tmp_path):
    path = tmp_path / "tokens"
    path.write_text("write pimech_in-clear-text labeller\n")
    srv = Server(f"sqlite:///{tmp_path / 'b.sqlite3'}", "--tokens-file", str(path))
    with pytest.raises(RuntimeError, match=r"cannot start: .*line 1: the second field must be a token's SHA-256"):
        srv.start()
    assert srv.proc is not None and srv.proc.returncode == 2
