"""``pimech token``: the service's tokens file."""

from __future__ import annotations

import argparse
import sys

from ..tokens import Tokens, add_token, revoke_token


def run(args: argparse.Namespace) -> None:
    if args.token_command == "new":
        token = add_token(args.tokens_file, args.scope, args.name)
        sys.stdout.write(token + "\n")
        sys.stderr.write(f"pimech: token {args.name!r} ({args.scope}) added to {args.tokens_file}; it is shown "
                         "this once; a running service reads it on SIGHUP\n")
    elif args.token_command == "list":
        for entry in Tokens.read(args.tokens_file).entries:
            sys.stdout.write(f"{entry.scope}\t{entry.name}\n")
    else:
        entry = revoke_token(args.tokens_file, args.name)
        sys.stderr.write(f"pimech: token {entry.name!r} removed from {args.tokens_file}; a running service "
                         "drops it on SIGHUP\n")
