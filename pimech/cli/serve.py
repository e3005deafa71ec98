"""``pimech serve``: the HTTP service (its extra: ``pip install 'pimech[service]'``)."""

from __future__ import annotations

import argparse

from pimech_service.server import serve

from .flags import serve_settings


def run(args: argparse.Namespace) -> None:
    serve(**{name: getattr(args, name) for name in serve_settings() if getattr(args, name) is not None})
