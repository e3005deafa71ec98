"""Browser annotation tools on their own origin: CORS, in Debian's Chromium.

A page served from a second local origin (another port) calls the service
with ``fetch``: from an allowed origin it uploads a model, reads its report
and canonicalises poses; from an origin that is not listed the browser blocks
every call. The service's own answers are checked too: preflights are
answered and cached, and the headers a client needs are exposed.
"""

from __future__ import annotations

import functools
import http.server
import json
import threading

import httpx
import pytest

from tests.support import shapes
from tests.support.browser import PAGE_TIMEOUT_MS, open_page
from tests.support.servers import Server, free_port

#: The page: three calls in a row, each result (or the error's name) in the document.
PAGE = """<!doctype html><meta charset="utf-8"><title>annotator</title><body>
<script>
const api = new URLSearchParams(location.search).get("api");
const points = %s;
async function calls() {
  const out = {};
  try {
    const up = await fetch(api + "/v1/objects", {method: "POST", headers: {"Content-Type": "application/json"},
                                                 body: JSON.stringify({points})});
    const created = await up.json();
    out.upload = [up.status, created.object_id, up.headers.get("ETag"), up.headers.get("Location"),
                  created.symmetry.group];
    const report = await fetch(api + "/v1/objects/" + created.object_id);
    out.report = [report.status, (await report.json()).symmetry.group];
    const poses = await fetch(api + "/v1/objects/" + created.object_id + "/poses/canonicalize", {
      method: "POST", headers: {"Content-Type": "application/json"},
      body: JSON.stringify([{cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1], cam_t_m2c: [0, 0, 500]}])});
    out.poses = [poses.status, (await poses.json()).length];
  } catch (err) {
    out.error = err.name;
  }
  document.body.setAttribute("data-result", JSON.stringify(out));
}
calls();
</script>"""


class Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # the test's own page server says nothing
        pass


@pytest.fixture(scope="module")
def page_origin(tmp_path_factory):
    """A static server of the annotator page on its own port: the page's origin."""
    folder = tmp_path_factory.mktemp("annotator")
    v, _ = shapes.prism(5, 20.0, 30.0)
    (folder / "index.html").write_text(PAGE % json.dumps(v.tolist()))
    port = free_port()
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), functools.partial(Quiet, directory=str(folder)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{port}"
    httpd.shutdown()


@pytest.fixture(scope="module")
def cors_server(tmp_path_factory, page_origin):
    srv = Server(f"sqlite:///{tmp_path_factory.mktemp('cors') / 'c.sqlite3'}",
                 env={"PIMECH_CORS_ORIGINS": f"https://annotate.example.org, {page_origin}"}).start()
    yield srv
    srv.stop()


def result(browser, page_url: str) -> dict:
    page, _, _ = open_page(browser, page_url, ("http://127.0.0.1", "http://localhost"))
    try:
        page.wait_for_selector("body[data-result]", state="attached", timeout=PAGE_TIMEOUT_MS)
        return json.loads(page.get_attribute("body", "data-result"))
    finally:
        page.close()


def test_an_allowed_origin_uploads_reads_and_canonicalises(browser, cors_server, page_origin):
    got = result(browser, f"{page_origin}/index.html?api={cors_server.url}")
    assert "error" not in got, got
    status, object_id, etag, location, group = got["upload"]
    assert status == 201 and etag == f'"{object_id}"' and location == f"/v1/objects/{object_id}"  # exposed
    assert got["report"] == [200, group] and got["poses"] == [200, 1]


def test_an_origin_not_listed_is_blocked_by_the_browser(browser, cors_server, page_origin):
    # The same page from another origin (localhost is not 127.0.0.1 to a browser): not listed.
    other = page_origin.replace("127.0.0.1", "localhost")
    got = result(browser, f"{other}/index.html?api={cors_server.url}")
    assert got == {"error": "TypeError"}, got  # fetch rejects: the browser withheld the answer


def test_preflights_are_answered_and_cached(cors_server, page_origin):
    preflight = httpx.options(cors_server.url + "/v1/objects", headers={
        "Origin": page_origin, "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "content-type, authorization"})
    assert preflight.status_code == 200
    assert preflight.headers["access-control-allow-origin"] == page_origin
    assert int(preflight.headers["access-control-max-age"]) > 0
    assert "POST" in preflight.headers["access-control-allow-methods"]
    assert "authorization" in preflight.headers["access-control-allow-headers"].lower()
    refused = httpx.options(cors_server.url + "/v1/objects", headers={
        "Origin": "https://elsewhere.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in refused.headers
    # A problem answer to an allowed origin carries the headers too, so the page can read it.
    missing = httpx.get(cors_server.url + "/v1/objects/" + "0" * 32, headers={"Origin": page_origin})
    assert missing.status_code == 404 and missing.headers["access-control-allow-origin"] == page_origin
    exposed = missing.headers["access-control-expose-headers"].lower()
    assert all(h in exposed for h in ("etag", "location", "retry-after", "x-request-id"))


def test_without_origins_there_is_no_cross_origin_access(tmp_path):
    srv = Server(f"sqlite:///{tmp_path / 'n.sqlite3'}").start()
    try:
        r = httpx.get(srv.url + "/healthz", headers={"Origin": "http://127.0.0.1:1"})
        assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    finally:
        srv.stop()


@pytest.mark.parametrize("origin", ["*", "http://a.example/path", "ftp://a.example"])
def test_a_bad_origin_is_one_line_and_exit_2(origin):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "pimech.cli", "serve", "--cors-origin", origin, "--port", "1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "cors_origins" in proc.stderr, proc.stderr
