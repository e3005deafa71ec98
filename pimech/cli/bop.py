"""``pimech bop``: whole BOP datasets. Each subcommand runs in a module of its own
(:data:`SUBCOMMANDS`): converting a dataset whose models are all cached loads neither
the analysis nor the review page that an audit needs."""

from __future__ import annotations

import argparse

from . import loaded

#: ``pimech bop <subcommand>``: the command module that runs it.
SUBCOMMANDS = {"convert": "bop_convert", "audit": "bop_audit", "eval": "bop_eval"}


def run(args: argparse.Namespace) -> None:
    loaded(SUBCOMMANDS[args.bop_command], "run")(args)
