"""The service's tokens: read at start, read again on ``SIGHUP``.

The format of the file is :mod:`pimech.tokens`'s. A reload swaps one
attribute, so a request being answered keeps the table it was checked
against, and a file that became unreadable keeps the tokens in force (and
says so in the log) rather than locking everybody out.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from pimech.tokens import TokenFileError, Tokens

log = logging.getLogger("pimech.service")


class TokenStore:
    """The tokens in force, or ``None`` when the service runs without a tokens file."""

    def __init__(self, path: str | None, on_reload: Callable[[str], None] = lambda result: None) -> None:
        self.path, self.on_reload = path, on_reload
        self.current: Tokens | None = Tokens.read(path) if path else None

    @property
    def enabled(self) -> bool:
        return self.current is not None

    def reload(self) -> None:
        """Read the file again; on a bad file the previous tokens stay in force."""
        if self.path is None:
            return
        try:
            tokens = Tokens.read(self.path)
        except TokenFileError as exc:
            log.error("tokens file not reloaded, the previous %d tokens stay in force: %s",
                      len(self.current.entries) if self.current else 0, exc)
            self.on_reload("failed")
            return
        self.current = tokens
        log.info("tokens file reloaded: %d tokens", len(tokens.entries))
        self.on_reload("ok")
