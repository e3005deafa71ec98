"""The committed OpenAPI schema, and a fuzz run of the live server from it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from pimech.io import MEDIA_TYPES
from pimech_service.main import create_app
from tests.support.servers import Server

ROOT = Path(__file__).resolve().parents[2]


def test_schema_has_not_drifted():
    committed = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    assert create_app().openapi() == committed, "run: python scripts/export_openapi.py"


def test_operation_ids_are_stable():
    ops = {op["operationId"] for path in create_app().openapi()["paths"].values() for op in path.values()}
    assert {"create_object", "get_object", "poses_to_principal", "poses_to_original",
            "poses_canonicalize", "healthz", "readyz", "metrics"} <= ops


@schemathesis.serializer(*sorted(MEDIA_TYPES), "application/vnd.apache.arrow.stream")
def _binary(ctx, value):  # fuzz the binary bodies as raw bytes too
    from schemathesis.transport.requests import binary_serializer

    return binary_serializer(ctx, value)


schema = schemathesis.openapi.from_path(ROOT / "openapi" / "openapi.json")


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    srv = Server(f"sqlite:///{tmp_path_factory.mktemp('fuzz') / 'c.sqlite3'}", "--max-upload-mb", "2").start()
    yield srv
    srv.stop()


@schema.parametrize()
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
def test_fuzz_no_server_errors(case, live):
    response = case.call(base_url=live.url, timeout=60)
    assert response.status_code < 500, (case.method, case.path, response.status_code, response.text[:300])
    if response.status_code >= 400 and response.status_code != 405:
        content_type = response.headers["content-type"]
        content_type = content_type[0] if isinstance(content_type, list) else content_type
        assert content_type.startswith("application/problem+json"), (case.path, response.status_code)
