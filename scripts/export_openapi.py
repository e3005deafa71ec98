"""Write the service's OpenAPI schema to openapi/openapi.json (run after any route change)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.main import create_app  # noqa: E402


def schema_text() -> str:
    return json.dumps(create_app().openapi(), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    (ROOT / "openapi" / "openapi.json").write_text(schema_text())
    print("wrote openapi/openapi.json")
