"""The participant's web app (Starlette): the page and its assets, the screens as server-sent
events, and the answers and continue buttons as JSON posts.

Every request is checked first (:class:`Guard`): on loopback its Host header must name this
machine (a page elsewhere cannot reach the server through DNS rebinding); with a token (always, on
any other interface) it must carry the token, as ``?token=`` or the ``X-Leapt-Token`` header.
All assets are package data (``participants/web/static``): the page loads nothing from elsewhere.
"""

from __future__ import annotations

import asyncio
import html
import json
import re
import secrets
from importlib import resources
from typing import Any
from urllib.parse import parse_qs

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, PlainTextResponse, Response, StreamingResponse
from starlette.routing import Route

from participants.web.board import Board

ASSETS = {"app.js": "text/javascript", "style.css": "text/css"}
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
TAB_RE = re.compile(r"[A-Za-z0-9_-]{8,64}")
POLL_S = 0.05  # how often an event stream looks for a new screen
KEEPALIVE_S = 10.0
SAVE_WAIT_S = 15.0  # an answer's request returns once it is on disk, or after this long
NO_TOKEN = ("This study page needs its access token: open the exact address leapt-study printed "
            "(it ends in ?token=...).")
HEADERS = {  # nothing from elsewhere, no framing, the token never leaves in a Referer
    "Cache-Control": "no-store",
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; object-src 'none'; "
                               "frame-ancestors 'none'",
    "Referrer-Policy": "no-referrer", "X-Content-Type-Options": "nosniff",
}


def asset(name: str) -> str:
    """A file of the page (package data)."""
    return (resources.files("participants.web") / "static" / name).read_text(encoding="utf-8")


class Guard:
    """ASGI middleware: refuse a request for another host (loopback only) or without the token."""

    def __init__(self, app: Any, token: str | None, loopback: bool) -> None:
        self.app, self.token, self.loopback = app, token, loopback

    def problem(self, scope: dict) -> str | None:
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        host = headers.get("host", "")
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        if self.loopback and name not in LOOPBACK_HOSTS:
            return f"This server answers only to 127.0.0.1, not to {host!r}."
        if self.token is not None:
            given = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token", [""])[0]
            given = given or headers.get("x-leapt-token", "")
            if not secrets.compare_digest(given.encode(), self.token.encode()):
                return NO_TOKEN
        return None

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] == "http" and (why := self.problem(scope)) is not None:
            await PlainTextResponse(why, status_code=403, headers=HEADERS)(scope, receive, send)
            return
        await self.app(scope, receive, send)


def _event(screen: dict[str, Any]) -> str:
    return f"data: {json.dumps(screen)}\n\n"


async def _body(request: Request) -> dict[str, Any]:
    try:
        data = await request.json()
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


def make_app(board: Board, token: str | None = None, loopback: bool = True) -> Guard:
    """The app serving `board`'s page (wrapped in its :class:`Guard`)."""
    query = f"?token={html.escape(token)}" if token else ""

    async def index(request: Request) -> Response:
        return Response(asset("index.html").replace("__QUERY__", query), media_type="text/html",
                        headers=HEADERS)

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in ASSETS:
            return PlainTextResponse("not found", status_code=404, headers=HEADERS)
        return Response(asset(name), media_type=ASSETS[name], headers=HEADERS)

    async def events(request: Request) -> Response:
        tab = request.query_params.get("tab", "")
        if not TAB_RE.fullmatch(tab):
            return PlainTextResponse("a tab id of 8-64 letters, digits, '-' or '_' is needed", status_code=400)
        conn = board.connect(tab)
        stream = _refused() if conn is None else _screens(board, tab, conn)
        return StreamingResponse(stream, media_type="text/event-stream", headers={**HEADERS, "X-Accel-Buffering": "no"})

    async def answer(request: Request) -> Response:
        d = await _body(request)
        step_id = str(d.get("step_id", ""))
        status = board.submit(str(d.get("tab", "")), step_id, str(d.get("key", "")), str(d.get("via", "")),
                              d.get("client_rt"))
        if status not in ("accepted", "duplicate"):
            return JSONResponse({"status": status}, status_code=403 if status == "not_yours" else 409)
        waited = 0.0
        while not board.is_saved(step_id) and waited < SAVE_WAIT_S:  # on disk before the page says so
            await asyncio.sleep(POLL_S)
            waited += POLL_S
        saved = board.is_saved(step_id)
        return JSONResponse({"status": "saved" if saved else "pending", "first": status == "accepted"},
                            status_code=200 if saved else 202)

    async def proceed(request: Request) -> Response:
        d = await _body(request)
        status = board.pass_gate(str(d.get("tab", "")), str(d.get("gate", "")), d)
        ok = status in ("passed", "duplicate")
        return JSONResponse({"status": status}, status_code=200 if ok else 403 if status == "not_yours" else 409)

    routes = [Route("/", index), Route("/static/{name}", static), Route("/api/events", events),
              Route("/api/answer", answer, methods=["POST"]), Route("/api/continue", proceed, methods=["POST"])]
    return Guard(Starlette(routes=routes), token, loopback)


async def _refused():
    yield _event({"page": "refused", "id": "refused"})


async def _screens(board: Board, tab: str, conn: int):
    """The screens of connection `conn`, each once, as server-sent events, until the client goes or
    another connection of the same tab takes over."""
    try:
        yield "retry: 1000\n\n"
        last, quiet = None, 0.0
        while True:
            now = board.current(conn)
            if now is None:
                yield _event({"page": "superseded", "id": "superseded"})
                return
            seq, screen = now
            if (seq, screen.get("saved")) != last:
                last, quiet = (seq, screen.get("saved")), 0.0
                yield _event(screen)
                board.sent(conn, seq)
            await asyncio.sleep(POLL_S)
            quiet += POLL_S
            if quiet >= KEEPALIVE_S:
                quiet = 0.0
                yield ": keep-alive\n\n"
    finally:
        board.disconnect(tab, conn)
