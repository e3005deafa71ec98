"""Who may call what: bearer tokens, and the page session of a person's browser.

With a tokens file (``--tokens-file``), every ``/v1`` operation needs a token:
``Authorization: Bearer <token>``. Uploading a model needs ``write``; reading
reports and converting poses (which changes nothing) needs ``read``. The
probes, the metrics, the API docs and static assets stay open.

A browser cannot put a header on a page it navigates to, so ``/login`` takes a
token once, from a form, and keeps it in an ``HttpOnly``, ``SameSite=Strict``
cookie: never in a URL, which access logs and browser histories keep. The
cookie only writes from the service's own pages: an upload that it
authenticates must come with ``Sec-Fetch-Site: same-origin`` or an ``Origin``
that is the service's own, so a page of another origin on the same site (another
port) cannot post with it.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Annotated

from fastapi import Request, Security
from fastapi.security import APIKeyCookie, HTTPAuthorizationCredentials, HTTPBearer

from pimech.tokens import SCOPES, Token

from .problems import Problem

#: The cookie that ``/login`` sets.
SESSION_COOKIE = "pimech_session"
#: What a challenge names (RFC 6750 §3).
REALM = "pimech"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

bearer = HTTPBearer(auto_error=False, scheme_name="bearer",
                    description="a token of the service's tokens file (`pimech token new`); needed only when the "
                                "service runs with --tokens-file")
page_session = APIKeyCookie(name=SESSION_COOKIE, auto_error=False, scheme_name="page_session",
                            description="the token a person gave to /login, kept by the browser for the service's "
                                        "own pages")


class SignInFirst(Exception):
    """A person's browser opened a page without a session: it is sent to ``/login``."""

    def __init__(self, next_path: str) -> None:
        self.next_path = next_path
        super().__init__(next_path)


def challenge(error: str | None = None, scope: str | None = None) -> dict[str, str]:
    """The ``WWW-Authenticate`` header of a 401 or 403 (RFC 6750 §3)."""
    parts = [f'realm="{REALM}"']
    if error is not None:
        parts.append(f'error="{error}"')
    if scope is not None:
        parts.append(f'scope="{scope}"')
    return {"WWW-Authenticate": "Bearer " + ", ".join(parts)}


def _same_origin(request: Request) -> bool:
    """Whether an unsafe request comes from the service's own pages."""
    site = request.headers.get("sec-fetch-site")
    if site is not None:
        return site == "same-origin"
    origin = request.headers.get("origin")
    return origin is not None and origin == f"{request.url.scheme}://{request.headers.get('host', '')}"


def token_of(request: Request, credentials: HTTPAuthorizationCredentials | None,
             cookie: str | None) -> Token | None:
    """The entry of the token this request carries; 401 when the service has tokens and it carries
    none that is known. ``None`` when the service runs without tokens."""
    tokens = request.app.state.tokens.current
    if tokens is None:
        return None
    if credentials is not None:
        entry = tokens.find(credentials.credentials)
    elif cookie is not None:
        entry = tokens.find(cookie)
        if entry is not None and request.method not in SAFE_METHODS and not _same_origin(request):
            raise Problem(403, "a page session writes only from the service's own pages; send the token as "
                               "Authorization: Bearer", headers=challenge("insufficient_scope"))
    else:
        raise Problem(401, "this service needs a token: send Authorization: Bearer <token>", headers=challenge())
    if entry is None:
        raise Problem(401, "the token is not known to this service (revoked, or from another service)",
                      headers=challenge("invalid_token"))
    request.state.token_name = entry.name
    return entry


def requires(scope: str) -> Callable[..., Awaitable[Token | None]]:
    """The dependency that lets a request through with a token of ``scope`` (or any, without tokens)."""
    if scope not in SCOPES:
        raise ValueError(f"unknown scope {scope!r}")

    async def check(request: Request,
                    credentials: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)],
                    cookie: Annotated[str | None, Security(page_session)]) -> Token | None:
        entry = token_of(request, credentials, cookie)
        if entry is not None and not entry.allows(scope):
            raise Problem(403, f"the token {entry.name!r} may only {entry.scope}; this needs {scope}",
                          headers=challenge("insufficient_scope", scope))
        return entry

    check.__name__ = f"requires_{scope}"
    return check


_read = requires("read")


async def page_access(request: Request,
                      credentials: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)],
                      cookie: Annotated[str | None, Security(page_session)]) -> Token | None:
    """``read``, where a browser without a valid session is sent to sign in instead of answered 401."""
    try:
        return await _read(request, credentials, cookie)
    except Problem as problem:
        if problem.status == 401 and credentials is None and "text/html" in request.headers.get("accept", ""):
            raise SignInFirst(request.url.path) from None
        raise


ReadAccess = Security(_read)
WriteAccess = Security(requires("write"))
PageAccess = Security(page_access)
