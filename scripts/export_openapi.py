"""Write the service's OpenAPI schema to openapi/openapi.json (run after any route change)."""

from __future__ import annotations

import json
from pathlib import Path

from pimech_service.main import create_app

ROOT = Path(__file__).resolve().parent.parent


def schema_text() -> str:
    return json.dumps(create_app().openapi(), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    (ROOT / "openapi" / "openapi.json").write_text(schema_text())
    print("wrote openapi/openapi.json")
