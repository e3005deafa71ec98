"""``/login`` and ``/logout``: a person's browser holds a token for the report pages.

The token travels once, in a form's body (never a URL), and is kept in an
``HttpOnly``, ``SameSite=Strict`` cookie (:mod:`..access` says what it may do).
"""

from __future__ import annotations

import html
import re
from typing import Annotated
from urllib.parse import parse_qs, quote

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import HTMLResponse, RedirectResponse

from ..access import SESSION_COOKIE, SignInFirst
from ..bodies import read_limited
from .views import PAGE_POLICY

router = APIRouter(include_in_schema=False)
#: A login form is a few hundred bytes; anything longer is not one.
MAX_FORM_BYTES = 4096
#: A person signs in again after twelve hours.
SESSION_MAX_AGE_S = 12 * 3600
#: A cookie value is a token of these characters (``pimech token new`` makes them so).
COOKIE_SAFE = re.compile(r"[A-Za-z0-9._~-]{1,256}")
#: Where a person may be sent after signing in: a path of this service, nothing else.
LOCAL_PATH = re.compile(r"/(?![/\\])[A-Za-z0-9._~!$&'()*+,;=:@%/-]*")
FORM = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>pimech — sign in</title>
<style>body{{font:16px system-ui,sans-serif;max-width:28em;margin:4em auto}}input,button{{font:inherit}}
input{{width:100%;box-sizing:border-box;margin:.5em 0}}.error{{color:#b00020}}</style></head>
<body><h1>pimech</h1><p>This service needs a token. It is kept by this browser, for this service's pages.</p>
{error}<form method="post" action="/login"><label for="token">Token</label>
<input id="token" name="token" type="password" autocomplete="current-password" required autofocus>
<input type="hidden" name="next" value="{next}"><button type="submit">Sign in</button></form></body></html>
"""


def _local(next_path: str | None) -> str:
    return next_path if next_path and LOCAL_PATH.fullmatch(next_path) else "/docs"


def _form(next_path: str, error: str | None = None, status: int = 200) -> HTMLResponse:
    shown = f'<p class="error" role="alert">{html.escape(error)}</p>' if error else ""
    page = FORM.format(error=shown, next=html.escape(next_path, quote=True))
    return HTMLResponse(page, status_code=status, headers={**PAGE_POLICY, "Cache-Control": "no-store"})


async def sign_in_redirect(request: Request, exc: Exception) -> Response:
    """The answer to :class:`SignInFirst`: the login form, then back to the page."""
    assert isinstance(exc, SignInFirst)
    return RedirectResponse(f"/login?next={quote(exc.next_path)}", status_code=303,
                            headers={"Cache-Control": "no-store"})


@router.get("/login")
async def login_form(next: Annotated[str | None, Query(max_length=2048)] = None) -> HTMLResponse:
    return _form(_local(next))


async def _form_fields(request: Request) -> dict[str, str]:
    """The form's fields, its body read within the service's body limits (and 413 past a form's size)."""
    body = await read_limited(request, request.app.state.settings, MAX_FORM_BYTES)
    fields = parse_qs(bytes(body).decode("utf-8", "replace"), max_num_fields=4)
    return {k: v[0] for k, v in fields.items()}


@router.post("/login")
async def login(request: Request) -> Response:
    try:
        fields = await _form_fields(request)
    except ValueError:  # more fields than a login form has
        fields = {}
    next_path = _local(fields.get("next"))
    tokens = request.app.state.tokens.current
    if tokens is None:  # an open service: nothing to keep
        return RedirectResponse(next_path, status_code=303)
    token = fields.get("token", "").strip()
    if not COOKIE_SAFE.fullmatch(token) or tokens.find(token) is None:
        return _form(next_path, "This token is not known to the service.", status=401)
    answer = RedirectResponse(next_path, status_code=303, headers={"Cache-Control": "no-store"})
    answer.set_cookie(SESSION_COOKIE, token, max_age=SESSION_MAX_AGE_S, path="/", httponly=True,
                      samesite="strict", secure=request.url.scheme == "https")
    return answer


@router.post("/logout")
async def logout() -> Response:
    answer = RedirectResponse("/login", status_code=303, headers={"Cache-Control": "no-store"})
    answer.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="strict")
    return answer
