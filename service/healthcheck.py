"""The container's health probe: ``python -m pimech_service.healthcheck``.

It reads the same settings as ``pimech serve`` (``PIMECH_HOST``/``PIMECH_PORT``),
so the probe follows the port the server really listens on, and asks
``/readyz`` (workers started, cache writable). Exit 0 when ready, 1 otherwise.
"""

from __future__ import annotations

import sys
import urllib.error
import urllib.request

from .core.config import Settings

#: A wildcard bind address is reached through the loopback interface.
_WILDCARDS = {"0.0.0.0": "127.0.0.1", "::": "::1", "": "127.0.0.1"}


def probe_url(settings: Settings) -> str:
    host = _WILDCARDS.get(settings.host, settings.host)
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{settings.port}/readyz"


def main() -> int:
    url = probe_url(Settings())
    try:
        with urllib.request.urlopen(url, timeout=3) as response:
            ok = response.status == 200
    except (urllib.error.URLError, OSError) as exc:
        sys.stderr.write(f"pimech healthcheck: {url}: {exc}\n")
        return 1
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
