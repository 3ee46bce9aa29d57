"""Checks of a request before it is routed (:class:`BodyLimit`, the ASGI middleware): a body
over the size limit is a 413, a slow one a 408, and NUL characters, which no database column
takes (PostgreSQL refuses them in text), are a 422 naming where they are."""
from __future__ import annotations

import json
from typing import Optional
from urllib.parse import unquote

import anyio
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from modsynth.service.errors import BodyTooLarge, FieldError, InvalidRequest, RequestTimeout


def nul_field(raw: bytes) -> Optional[str]:
    """The dotted path of the first key or string of a JSON body that holds a NUL character;
    None if there is none (or the body is not JSON: the parser reports that)."""
    if b"\\u0000" not in raw:  # JSON can only carry NUL escaped (\\u0000, lowercase u)
        return None
    try:
        doc = json.loads(raw)
    except (ValueError, RecursionError):
        return None
    stack: list[tuple[object, str]] = [(doc, "")]
    while stack:  # iterative: any nesting depth is walked safely
        node, path = stack.pop()
        if isinstance(node, str) and "\x00" in node:
            return path or "(body)"
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            if isinstance(k, str) and "\x00" in k:
                return f"{path}.{k!r}".lstrip(".")
            stack.append((v, f"{path}.{k}".lstrip(".")))
    return None


def nul_in_url(path: str, query: bytes) -> Optional[str]:
    """``path`` or ``query`` when the URL (percent-decoded) holds a NUL character, else None."""
    if "\x00" in unquote(path):
        return "path"
    if b"%00" in query or b"\x00" in query:
        return "query"
    return None


class BodyLimit:
    """ASGI middleware: 413 for a body over ``limit`` bytes, declared or streamed; 422 for
    a NUL character in the URL or the body (no database column takes it)."""

    def __init__(self, app: ASGIApp, limit: int, timeout_s: float = 30.0):
        self.app, self.limit, self.timeout_s = app, limit, timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        where = nul_in_url(scope["path"], scope.get("query_string", b""))
        if where:
            return await _nul(where).response()(scope, receive, send)
        too_large = BodyTooLarge(f"request body is over the limit of {self.limit} bytes")
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            return await too_large.response()(scope, receive, send)
        chunks, size, more = [], 0, True
        with anyio.move_on_after(self.timeout_s) as read:  # a slow upload must not hold a slot forever
            while more:
                message = await receive()
                if message["type"] != "http.request":
                    break
                chunks.append(message.get("body", b""))
                size += len(chunks[-1])
                more = message.get("more_body", False)
                if size > self.limit:
                    return await too_large.response()(scope, receive, send)
        if read.cancelled_caught:
            slow = RequestTimeout(f"the request body was not received within {self.timeout_s:g} s")
            return await slow.response()(scope, receive, send)
        body = b"".join(chunks)
        if b"\\u0000" in body:  # rare: only then is the body parsed here, off the loop
            field = await anyio.to_thread.run_sync(nul_field, body)
            if field:
                return await _nul(field).response()(scope, receive, send)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


def _nul(field: str) -> InvalidRequest:
    return InvalidRequest(f"{field}: NUL characters are not allowed", [FieldError(field=field, message="contains a "
                                                                                  "NUL character")])
