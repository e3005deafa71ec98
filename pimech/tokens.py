"""Access tokens of the service: the tokens file, one place for its format.

A tokens file holds one line per token: its scope, the SHA-256 of the token
(hex) and a name, separated by blanks; ``#`` starts a comment. It never holds a
token in clear text, so it can be mounted read-only into every replica and
checked into a secret store as it is::

    # scope  sha256(token)                                                     name
    write    9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08  labeller
    read     60303ae22b998861bce3b28f33eec1be758a213c86c93c076dbe9f558c11c752  dashboard

``write`` includes ``read``. Only the standard library is used: the CLI makes
tokens without the service installed.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import re
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path

from .errors import PimechError
from .files import write_atomic

#: The scopes, weakest first: a scope allows every scope before it.
SCOPES = ("read", "write")
#: A new token: a fixed prefix (secret scanners and people recognise it) and 256 random bits.
TOKEN_PREFIX = "pimech_"
TOKEN_BYTES = 32
#: A name is one word; it is what logs and ``token list`` show of a token.
NAME = re.compile(r"[A-Za-z0-9._@-]{1,64}")
DIGEST = re.compile(r"[0-9a-f]{64}")


class TokenFileError(PimechError):
    """A tokens file that cannot be used as it is."""

    def __init__(self, path: str | os.PathLike[str], message: str) -> None:
        super().__init__(str(path), message)


@dataclass(frozen=True)
class Token:
    """One line of a tokens file: what a token may do, and who holds it."""

    scope: str
    digest: str
    name: str

    def allows(self, scope: str) -> bool:
        """Whether this token's scope includes ``scope`` (``write`` includes ``read``)."""
        return SCOPES.index(self.scope) >= SCOPES.index(scope)


def digest_of(token: str) -> str:
    """The SHA-256 of a token, as the tokens file stores it."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(TOKEN_BYTES)


def _parse_line(path: str | os.PathLike[str], number: int, line: str) -> Token | None:
    text = line.split("#", 1)[0].strip()
    if not text:
        return None
    fields = text.split()
    if len(fields) != 3:
        raise TokenFileError(path, f"line {number}: expected 'scope sha256 name', got {len(fields)} fields")
    scope, digest, name = fields
    if scope not in SCOPES:
        raise TokenFileError(path, f"line {number}: scope must be one of {', '.join(SCOPES)}, not {scope!r}")
    if not DIGEST.fullmatch(digest):
        raise TokenFileError(path, f"line {number}: the second field must be a token's SHA-256 (64 lowercase "
                                   "hex digits); the file never holds a token itself")
    if not NAME.fullmatch(name):
        raise TokenFileError(path, f"line {number}: a name is 1 to 64 letters, digits or ._@-")
    return Token(scope, digest, name)


class Tokens:
    """The tokens of one tokens file, looked up in constant time."""

    def __init__(self, entries: list[Token]) -> None:
        self.entries = tuple(entries)

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> Tokens:
        """Parse a tokens file; :class:`TokenFileError` names the first bad line."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise TokenFileError(path, f"cannot read the tokens file ({getattr(exc, 'strerror', None) or exc})") \
                from None
        entries: list[Token] = []
        seen_digests: set[str] = set()
        seen_names: set[str] = set()
        for number, line in enumerate(text.splitlines(), 1):
            entry = _parse_line(path, number, line)
            if entry is None:
                continue
            if entry.digest in seen_digests or entry.name in seen_names:
                raise TokenFileError(path, f"line {number}: the token or the name {entry.name!r} is listed twice")
            seen_digests.add(entry.digest)
            seen_names.add(entry.name)
            entries.append(entry)
        return cls(entries)

    def find(self, token: str) -> Token | None:
        """The entry of ``token``, or ``None``.

        Every entry is compared, with :func:`hmac.compare_digest`, whatever
        matches: the time taken says nothing about how much of a digest matched
        nor about where in the file it is.
        """
        presented = digest_of(token).encode()
        found = None
        for entry in self.entries:
            if hmac.compare_digest(presented, entry.digest.encode()):
                found = entry
        return found

    def names(self) -> list[str]:
        return [e.name for e in self.entries]


def add_token(path: str | os.PathLike[str], scope: str, name: str) -> str:
    """Append a new token of ``scope`` named ``name`` to the tokens file (made, mode 0600, if
    missing) and return the token: the only time it exists in clear text."""
    if scope not in SCOPES:
        raise TokenFileError(path, f"scope must be one of {', '.join(SCOPES)}, not {scope!r}")
    if not NAME.fullmatch(name):
        raise TokenFileError(path, "a name is 1 to 64 letters, digits or ._@-")
    existing = Tokens.read(path) if Path(path).exists() else Tokens([])
    if name in existing.names():
        raise TokenFileError(path, f"a token named {name!r} is listed already")
    token = new_token()
    line = f"{scope} {digest_of(token)} {name}\n"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
    except OSError as exc:
        raise TokenFileError(path, f"cannot write the tokens file ({exc.strerror})") from None
    with os.fdopen(fd, "a", encoding="utf-8") as out:
        if out.tell() and not Path(path).read_bytes().endswith(b"\n"):
            line = "\n" + line
        out.write(line)  # one append: a reader sees the line whole or not at all
    return token


def revoke_token(path: str | os.PathLike[str], name: str) -> Token:
    """Remove the token named ``name`` from the tokens file (rewritten atomically, other lines and
    comments kept) and return its entry; a running service drops it on ``SIGHUP``."""
    tokens = Tokens.read(path)
    entry = next((e for e in tokens.entries if e.name == name), None)
    if entry is None:
        raise TokenFileError(path, f"no token named {name!r} (listed: {', '.join(tokens.names()) or 'none'})")
    lines = Path(path).read_text(encoding="utf-8").splitlines(keepends=True)
    kept = [line for line in lines if entry.digest not in line.split("#", 1)[0].split()]
    # The file keeps its mode: a tokens file readable by nobody else stays so.
    write_atomic(Path(path), "".join(kept).encode("utf-8"), mode=stat.S_IMODE(os.stat(path).st_mode))
    return entry
