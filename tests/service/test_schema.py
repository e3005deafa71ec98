"""The committed OpenAPI schema, and schemathesis (every check) against a live server with tokens."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from pimech.tokens import add_token
from pimech_service.main import create_app
from tests.support import shapes
from tests.support.servers import Server, ply_bytes

ROOT = Path(__file__).resolve().parents[2]


def test_schema_has_not_drifted():
    committed = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    assert create_app().openapi() == committed, "run: python scripts/export_openapi.py"


def test_operation_ids_are_stable():
    ops = {op["operationId"] for path in create_app().openapi()["paths"].values() for op in path.values()}
    assert {"create_object", "get_object", "poses_to_principal", "poses_to_original",
            "poses_canonicalize", "healthz", "readyz", "metrics"} <= ops


def test_an_upload_links_to_every_operation_on_its_object():
    paths = create_app().openapi()["paths"]
    takes_id = {op["operationId"] for path, item in paths.items() if "{object_id}" in path for op in item.values()}
    for status in ("200", "201"):
        links = paths["/v1/objects"]["post"]["responses"][status]["links"]
        assert {link["operationId"] for link in links.values()} == takes_id
        assert all(link["parameters"] == {"object_id": "$response.body#/object_id"} for link in links.values())


def test_every_v1_operation_declares_the_bearer_scheme():
    spec = create_app().openapi()
    scheme = spec["components"]["securitySchemes"]["bearer"]
    assert (scheme["type"], scheme["scheme"]) == ("http", "bearer")
    for path, item in spec["paths"].items():
        for op in item.values():
            declared = {name for requirement in op.get("security", []) for name in requirement}
            assert ("bearer" in declared) == path.startswith("/v1/"), (path, declared)


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """A real server with tokens, and one object on it: the operations on an object are fuzzed on
    that object (a model file's content is no schema's, so generated uploads seldom make one)."""
    folder = tmp_path_factory.mktemp("fuzz")
    token = add_token(folder / "tokens", "write", "fuzzer")
    srv = Server(f"sqlite:///{folder / 'c.sqlite3'}", "--max-upload-mb", "2", "--tokens-file",
                 str(folder / "tokens")).start()
    v, f = shapes.prism(5, 20.0, 30.0)
    up = httpx.post(srv.url + "/v1/objects", content=ply_bytes(v, f), timeout=120,
                    headers={"content-type": "model/ply", "Authorization": f"Bearer {token}"})
    assert up.status_code == 201, up.text
    yield srv, token, up.json()["object_id"], folder
    srv.stop()


def test_schemathesis_finds_no_failure_with_every_check(live):
    """``schemathesis run --checks all``, with the project's configuration, over every operation:
    examples, coverage, fuzzing and the stateful phase that follows the links."""
    srv, token, object_id, folder = live
    config = folder / "schemathesis.toml"
    project = (ROOT / "schemathesis.toml").read_text().replace('hooks = "', f'hooks = "{ROOT}/')
    config.write_text(project + f'\n[parameters]\n"path.object_id" = "{object_id}"\n')
    proc = subprocess.run([str(Path(sys.executable).with_name("schemathesis")), "--config-file", str(config),
                           "--no-color", "run", str(ROOT / "openapi" / "openapi.json"), "--url", srv.url,
                           "--checks", "all", "-H", f"Authorization: Bearer {token}", "--max-examples", "25",
                           "--workers", "1", "--request-timeout", "120"],
                          capture_output=True, text=True, timeout=1200, cwd=folder)
    summary = proc.stdout[-6000:]
    assert proc.returncode == 0, summary
    spec = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    operations = sum(len(item) for item in spec["paths"].values())
    assert f"Tested: {operations}" in summary and " failure" not in summary.replace("0 failures", ""), summary
